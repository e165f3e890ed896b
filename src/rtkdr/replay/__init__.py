"""Replay: feed a drive to the engine, one sample at a time, and collect the track."""

from rtkdr.replay.run import RunError, RunResult, params_for_drive, run_drive

__all__ = ["RunError", "RunResult", "params_for_drive", "run_drive"]

"""Evaluation as a library (the CLI is a thin layer on top): errors against a reference."""

from rtkdr.eval.metrics import (
    DriftStats,
    ErrorSeries,
    ErrorStats,
    Evaluation,
    SegmentMetrics,
    TrackMetrics,
    error_series,
    evaluate_track,
)
from rtkdr.eval.drive_eval import EvalError, evaluate_drive, evaluation_plane, rtk_only_track

__all__ = [
    "DriftStats",
    "ErrorSeries",
    "ErrorStats",
    "EvalError",
    "Evaluation",
    "SegmentMetrics",
    "TrackMetrics",
    "error_series",
    "evaluate_drive",
    "evaluate_track",
    "evaluation_plane",
    "rtk_only_track",
]

"""One studio run: ``run_drive`` with a recording of what the epoch debugger needs.

Through ``run_drive``'s ``on_sample`` hook (the engine is not touched) every
speed-sensor step is kept with the raw yaw rate the engine had last seen when
it made the step, and every GNSS fix with the number of steps made before it
arrived. From that :mod:`rtkdr.studio.epochs` rebuilds the odometry and
replays interval DR for any epoch.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rtkdr.core import Params
from rtkdr.core.types import GnssPosition, StepOutput, YawRate
from rtkdr.io.drive import Drive
from rtkdr.replay.run import RunResult, run_drive

# the StepOutput diagnostics about the last fix (issue 27): the engine's own record of why it was (not) applied
FIX_DIAG_FIELDS: tuple[str, ...] = tuple(f for f in StepOutput._fields if f.startswith(("fix_", "validation_base", "validation_fit",
                                                                                   "validation_distance", "validation_error_fused",
                                                                                   "validation_passed", "validation_window", "gate_", "graph_")))


@dataclass(frozen=True)
class StepColumns:
    """Per speed-sensor step (engine clock, s; SI units): the arrays the epoch replay uses.

    ``yaw_raw_rps`` is the last raw yaw-rate sample pushed before the step (nan
    before the first); the engine subtracts ``yaw_offset_rps`` from it.
    """

    t_s: np.ndarray
    speed_mps: np.ndarray
    slope_rad: np.ndarray
    yaw_offset_rps: np.ndarray
    wheel_scale: np.ndarray
    standstill: np.ndarray
    yaw_raw_rps: np.ndarray
    validation_error_m: np.ndarray
    gnss_trusted: np.ndarray
    gnss_reject_reason: np.ndarray
    yaw_rad: np.ndarray
    validation_threshold_m: np.ndarray  # the engine's 3.3 threshold of the last epoch
    gnss_latency_s: np.ndarray  # configured + learned latency in use
    yaw_offset_std_rps: np.ndarray  # the filter's offset std (0: paper fusion)
    wheel_scale_std: np.ndarray
    fix_diag: dict[str, np.ndarray]  # the engine's record of the last fix, per step (FIX_DIAG_FIELDS; the epoch debugger)


@dataclass(frozen=True)
class FixRecord:
    """Every GNSS fix as pushed (the run's plane, m) and how many steps preceded its arrival."""

    t_s: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    fix: np.ndarray
    h_std_m: np.ndarray
    steps_before: np.ndarray


@dataclass(frozen=True)
class StudioRun:
    """A finished run: the engine's result, the recording, the evaluation columns and the wall time."""

    run_id: int
    result: RunResult
    steps: StepColumns
    fixes: FixRecord
    overrides: dict
    metrics: dict[str, float]
    segment_metrics: dict[str, dict[str, float]]
    wall_s: float


TICK_EVERY = 2000  # input samples between progress ticks (run_drive's own progress comes every 20000)


def run_recorded(drive: Drive, params: Params, progress: Callable[[float], None] | None = None) -> tuple[RunResult, StepColumns, FixRecord]:
    """``run_drive`` over the drive, recording :class:`StepColumns` and :class:`FixRecord`.

    progress(fraction) is called every ``TICK_EVERY`` input samples; an exception it raises (a cancelled job) stops the run.
    """
    step_rows: list = []
    yaw_at_step: list[float] = []
    fix_rows: list[GnssPosition] = []
    fix_steps: list[int] = []
    last_yaw = [math.nan]
    n_total = max(len(drive.gnss) + len(drive.wheels) + len(drive.yaw_rate) + len(drive.imu), 1)
    n_seen = [0]

    def record(sample, out) -> None:
        n_seen[0] += 1
        if progress is not None and n_seen[0] % TICK_EVERY == 0:
            progress(min(n_seen[0] / n_total, 1.0))
        if out is not None:
            step_rows.append(out)
            yaw_at_step.append(last_yaw[0])
        elif isinstance(sample, YawRate):
            last_yaw[0] = sample.yaw_rate_rps
        elif isinstance(sample, GnssPosition):
            fix_rows.append(sample)
            fix_steps.append(len(step_rows))

    result = run_drive(drive, params, progress=progress, on_sample=record)

    def col(name: str, dtype=float) -> np.ndarray:
        return np.asarray([getattr(s, name) for s in step_rows], dtype=dtype)

    steps = StepColumns(
        t_s=col("t_s"), speed_mps=col("speed_mps"), slope_rad=col("slope_rad"), yaw_offset_rps=col("yaw_offset_rps"),
        wheel_scale=col("wheel_scale"), standstill=col("standstill", bool), yaw_raw_rps=np.asarray(yaw_at_step, float),
        validation_error_m=col("validation_error_m"), gnss_trusted=col("gnss_trusted", bool),
        gnss_reject_reason=col("gnss_reject_reason", object), yaw_rad=col("yaw_rad"),
        validation_threshold_m=col("validation_threshold_m"), gnss_latency_s=col("gnss_latency_s"),
        yaw_offset_std_rps=col("yaw_offset_std_rps"), wheel_scale_std=col("wheel_scale_std"),
        fix_diag={name: col(name) for name in FIX_DIAG_FIELDS},
    )
    fixes = FixRecord(
        t_s=np.asarray([g.t_s for g in fix_rows], float), east_m=np.asarray([g.east_m for g in fix_rows], float),
        north_m=np.asarray([g.north_m for g in fix_rows], float), fix=np.asarray([int(g.fix) for g in fix_rows], int),
        h_std_m=np.asarray([g.h_std_m for g in fix_rows], float), steps_before=np.asarray(fix_steps, int),
    )
    return result, steps, fixes


def evaluate_run(result: RunResult, drive: Drive) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    """The sweep's metric columns (fused and ``rtk_``) and, per segment label, its fused lateral/horizontal stats."""
    from rtkdr.eval import evaluate_drive
    from rtkdr.sweep.metrics import calibration_columns, evaluation_columns

    if drive.reference is None or not len(drive.reference.t_s):
        return calibration_columns(result.calibration_end), {}
    ev = evaluate_drive(result.track, drive)
    segs: dict[str, dict[str, float]] = {}
    for label, seg in sorted(ev.fused.segments.items()):
        segs[label] = {"coverage": float(seg.coverage), "lat_rms_m": float(seg.lateral.rms_m), "lat_p95_m": float(seg.lateral.p95_m),
                       "lat_max_m": float(seg.lateral.max_m), "hz_rms_m": float(seg.horizontal.rms_m), "hz_p95_m": float(seg.horizontal.p95_m)}
    return {**evaluation_columns(ev), **calibration_columns(result.calibration_end)}, segs


def studio_run(run_id: int, drive: Drive, params: Params, overrides: dict, progress: Callable[[float], None] | None = None) -> StudioRun:
    """Run, record and evaluate one drive with ``params`` (built from ``overrides`` by the caller).

    progress(fraction of the replay): also called once more (1.0) before the evaluation, so a cancel stops there too.
    """
    t0 = time.perf_counter()
    result, steps, fixes = run_recorded(drive, params, progress)
    if progress is not None:
        progress(1.0)
    metrics, segs = evaluate_run(result, drive)
    return StudioRun(run_id, result, steps, fixes, dict(overrides), metrics, segs, time.perf_counter() - t0)

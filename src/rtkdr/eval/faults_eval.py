"""How much a fault hurts: a faulty run beside the same drive's clean run (docs/faults.md).

Both tracks are read at the reference epochs in the evaluation plane; the
*damage* is how far the faulty track is from the clean one (not from the
reference: the clean run's own error is not the fault's doing). Recovery is
the time after the fault's end from which the damage stays below a tolerance
and the expected flag is gone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.eval.drive_eval import evaluation_plane
from rtkdr.eval.metrics import error_series, interpolate_track
from rtkdr.faults import Fault, apply_faults
from rtkdr.io.drive import Drive
from rtkdr.io.track import Track
from rtkdr.replay import RunResult, params_for_drive, run_drive

RECOVERY_TOL_M = 0.3  # damage below this counts as recovered (lane-level: a tenth of a lane)
RECOVERY_HOLD_S = 1.0  # ... with the fault's flag gone for at least this long
FLAG_SEPARATOR = ";"


@dataclass(frozen=True)
class FaultImpact:
    """One fault on one drive, measured against the clean run."""

    fault: Fault
    t_start_s: float  # absolute window
    t_end_s: float
    rows_in_window: int  # output rows inside the window (the output kept going)
    flagged_share: float  # share of those rows that carry the expected flag (nan: no flag expected)
    max_damage_m: float  # max |faulty - clean| during the window and up to recovery
    max_error_m: float  # max horizontal error against the reference, window + 10 s after
    clean_max_error_m: float  # the clean run's over the same epochs
    recovery_s: float  # from the window's end to the first epoch back within RECOVERY_TOL_M, flag gone (inf: never)
    h_std_ok: bool  # h_std never below the clean run's (by more than 1 mm) in the window
    result: RunResult


def flag_mask(track: Track, flag: str) -> np.ndarray:
    return np.array([flag in f.split(FLAG_SEPARATOR) for f in track.faults], dtype=bool)


def _positions(track: Track, drive: Drive):
    plane = evaluation_plane(drive)
    ref = drive.reference
    assert ref is not None
    e, n = plane.to_grid(track.lat_deg, track.lon_deg)
    pe, pn, std = interpolate_track(track, ref.t_s, e, n)
    return pe, pn, std


def measure(drive: Drive, fault: Fault, flag: str | None, clean: RunResult | None = None, seed: int = 0,
            overrides: dict | None = None, settle_s: float = 10.0) -> FaultImpact:
    """Run ``drive`` with and without ``fault``; ``flag`` is the StepOutput.faults flag the fault should raise."""
    params = params_for_drive(drive, overrides=overrides)
    clean = clean or run_drive(drive, params)
    faulty_drive = apply_faults(drive, [fault], seed)
    seg = faulty_drive.segments[-1]
    result = run_drive(faulty_drive, params)
    ref = drive.reference
    assert ref is not None
    t = ref.t_s
    ce, cn, cstd = _positions(clean.track, drive)
    fe, fn, fstd = _positions(result.track, drive)
    damage = np.hypot(fe - ce, fn - cn)
    err = error_series(result.track, ref, evaluation_plane(drive)).horizontal_m
    cerr = error_series(clean.track, ref, evaluation_plane(drive)).horizontal_m
    tt = result.track.t_s
    inside_rows = (tt >= seg.t_start_s) & (tt <= seg.t_end_s)
    flagged = flag_mask(result.track, flag) if flag else np.zeros(len(tt), bool)
    share = float(flagged[inside_rows].mean()) if flag and inside_rows.any() else math.nan
    # recovery: the first reference epoch after the window back within tolerance of the clean run, with the flag
    # gone from then on for at least RECOVERY_HOLD_S
    after = t > seg.t_end_s
    recovery = math.inf
    fl_t = tt[flagged] if flag else np.zeros(0)
    for ti, dmg in zip(t[after], damage[after]):
        if dmg < RECOVERY_TOL_M and not ((fl_t >= ti) & (fl_t <= ti + RECOVERY_HOLD_S)).any():
            recovery = float(ti - seg.t_end_s)
            break
    judged = (t >= seg.t_start_s) & (t <= seg.t_end_s + max(settle_s, 0.0 if not math.isfinite(recovery) else recovery))
    window = (t >= seg.t_start_s) & (t <= seg.t_end_s + settle_s)
    finite_damage = damage[judged & np.isfinite(damage)]
    in_win = (t >= seg.t_start_s) & (t <= seg.t_end_s) & np.isfinite(fstd) & np.isfinite(cstd)
    return FaultImpact(
        fault=fault, t_start_s=seg.t_start_s, t_end_s=seg.t_end_s, rows_in_window=int(inside_rows.sum()),
        flagged_share=share, max_damage_m=float(finite_damage.max()) if len(finite_damage) else math.nan,
        max_error_m=float(np.nanmax(err[window])) if np.isfinite(err[window]).any() else math.nan,
        clean_max_error_m=float(np.nanmax(cerr[window])) if np.isfinite(cerr[window]).any() else math.nan,
        recovery_s=recovery, h_std_ok=bool(np.all(fstd[in_win] >= cstd[in_win] - 1e-3)), result=result,
    )

"""The batch graph's result laid into the causal run's steps (``rtkdr run --smooth``)."""

from __future__ import annotations

import math

import numpy as np

from rtkdr.core.types import Calibration, Mode, Status
from rtkdr.graph.batch import GraphSolution, solve
from rtkdr.graph.fixes import fix_arrays
from rtkdr.graph.preintegration import OdometryRecord


def smooth_steps(steps: list, record_rows: list, verdicts: list, gnss_fixes: list, positions: list, params,
                 start: Calibration, calibrated: bool, course_yaw_rad: np.ndarray | None = None) -> tuple[list, Calibration, list[str], GraphSolution | None]:
    """The StepOutputs with the graph's pose, h_std, heading std and calibration in every row the record
    covers (every step after the first). Rows the causal filter had not initialised get the graph's position
    too: mode gnss where a used fix is within gnss.timeout_s, else dr; status fused."""
    rec = OdometryRecord.from_rows(record_rows)
    notes: list[str] = []
    fixes = fix_arrays(gnss_fixes, positions, params, verdicts, course_yaw_rad)
    if len(rec) < 2 or len(fixes) == 0:
        notes.append("smoothing skipped: the factor graph needs speed steps and usable fixes")
        return steps, start, notes, None
    t_steps = np.fromiter((s.t_s for s in steps), dtype=float, count=len(steps))
    idx = np.searchsorted(t_steps, rec.t_s)
    if len(idx) and (idx.max() >= len(steps) or not np.array_equal(t_steps[idx], rec.t_s)):
        raise ValueError("the odometry record does not line up with the steps")
    causal = np.array([(steps[k].east_m, steps[k].north_m, steps[k].yaw_rad) for k in idx.tolist()], dtype=float).reshape(-1, 3)
    lat = [s.gnss_latency_s for s in steps if math.isfinite(s.gnss_latency_s) and s.mode != Mode.INIT]
    sol = solve(rec, fixes, params, start, calibrated, causal, lat[-1] if lat else math.nan)
    if not math.isfinite(sol.latency_s):
        raise ValueError("the factor graph did not converge (latency not finite)")
    fix_t = fixes.t_s[sol.fix_index]
    near = np.zeros(len(rec), dtype=bool)
    if len(fix_t):
        j = np.clip(np.searchsorted(fix_t, rec.t_s), 1, len(fix_t) - 1) if len(fix_t) > 1 else np.zeros(len(rec), int)
        gap = np.minimum(np.abs(fix_t[j] - rec.t_s), np.abs(fix_t[np.maximum(j - 1, 0)] - rec.t_s))
        near = gap <= params.gnss.timeout_s
    out = list(steps)
    pose = sol.pose.tolist()
    for r, k in enumerate(idx.tolist()):
        s = steps[k]
        e, n, y = pose[r]
        changes = dict(east_m=e, north_m=n, yaw_rad=y, h_std_m=float(sol.h_std_m[r]),
                       heading_std_rad=float(sol.heading_std_rad[r]), correction_m=0.0,
                       yaw_offset_rps=float(sol.yaw_offset_rps[r]), wheel_scale=float(sol.wheel_scale[r]),
                       gnss_latency_s=sol.latency_s)
        if s.mode == Mode.INIT:
            changes.update(mode=Mode.GNSS if near[r] else Mode.DR, status=Status.FUSED)
        out[k] = s._replace(**changes)
    end = Calibration(yaw_offset_rps=float(sol.yaw_offset_rps[-1]), mount_pitch_rad=start.mount_pitch_rad,
                      wheel_scale=float(sol.wheel_scale[-1]), gnss_latency_s=sol.latency_s - params.gnss.latency_s,
                      learned=True)
    outliers = int(np.sum(sol.fix_weight < 0.1))
    notes.append(
        f"smoothed: factor graph (GTSAM) over {sol.n_nodes} nodes and {len(sol.fix_index)} fixes "
        f"({len(fixes) - len(sol.fix_index)} outside the speed steps; {sol.n_velocity} with course and speed), "
        + ", ".join(f"{name} {it} it" for name, it in sol.passes)
        + f"; {outliers} fixes weighted below 0.1, std scaled x{np.median(sol.fix_std_factor):.2f} (median) (docs/algorithm.md, Factor graph)"
    )
    return out, end, notes, sol

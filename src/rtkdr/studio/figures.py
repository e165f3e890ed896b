"""The studio's panels as JSON: the viewer's own plotly figures (rtkdr.viewer.html), four tracks.

Tracks, as the paper's tool shows them: the reference, the GNSS-only
baseline (the drive's fixes), the previous run and the current run. The
plan's trust markers are the current run's decisions. Times on the page are
seconds since ``t0_unix_s`` (the earliest track sample), as in ``rtkdr view``.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from rtkdr.eval.metrics import MAX_GAP_S, reference_grid
from rtkdr.io.drive import Drive
from rtkdr.studio.recording import StudioRun
from rtkdr.viewer import html as vh
from rtkdr.viewer.matching import PlaneLanes
from rtkdr.viewer.tracks import ViewTrack, default_tracks

CURRENT, PREVIOUS = "current run", "previous run"


def clean(obj: Any) -> Any:
    """JSON-safe: nan/inf -> None, numpy scalars -> Python, tuples -> lists."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def studio_tracks(drive: Drive, current: StudioRun | None, previous: StudioRun | None) -> list[ViewTrack]:
    runs: list[ViewTrack] = []
    if previous is not None:
        runs.append(ViewTrack(PREVIOUS, previous.result.track, "other", has_trust=False, has_diagnostics=True))
    if current is not None:
        runs.append(ViewTrack(CURRENT, current.result.track, "fused", has_trust=True, has_diagnostics=True))
    return default_tracks(drive, runs)


def internals_figure(drive: Drive, current: StudioRun | None, previous: StudioRun | None, max_points: int = vh.MAX_POINTS) -> dict[str, Any]:
    """The internal-variables panel (plotly JSON): built on demand, it is the largest figure (~0.8 MB, ~0.3 s)."""
    tracks = studio_tracks(drive, current, previous)
    starts = [float(np.nanmin(t.track.t_s)) for t in tracks if len(t.track)]
    t0 = min(starts) if starts else 0.0
    return json.loads(vh._internals_figure(drive, tracks, vh._colours(tracks), max_points, t0).to_json(validate=False))


def view_payload(drive: Drive, current: StudioRun | None, previous: StudioRun | None, max_points: int = vh.MAX_POINTS,
                 lane_map=None) -> dict[str, Any]:
    """The plan and lateral figures (plotly JSON) and the cursor data, built as ``rtkdr view`` builds its page.

    lane_map: the drive's HD lanes (:class:`rtkdr.viewer.lanes.LaneMap`), drawn under the plan, or None.
    """
    tracks = studio_tracks(drive, current, previous)
    plane = vh.view_plane(drive)
    starts = [float(np.nanmin(t.track.t_s)) for t in tracks if len(t.track)]
    t0 = min(starts) if starts else 0.0
    colours = vh._colours(tracks)
    grid = {}
    cursor = []
    for vt in tracks:
        e, n = plane.to_grid(vt.track.lat_deg, vt.track.lon_deg)
        grid[vt.name] = (e, n)
        idx = vh.decimation_index(len(vt.track), max_points)
        gap_s = max(MAX_GAP_S, 3.0 * vh._median_dt(vt.track.t_s[idx]))
        cursor.append({"name": vt.name, "t": vh._r(vt.track.t_s[idx] - t0, 3), "x": vh._r(e[idx], 2), "y": vh._r(n[idx], 2),
                       "gap_s": round(gap_s, 3), "mode": [str(m) for m in vt.track.mode[idx]] if vt.role != "reference" else None})
    lanes_pl = PlaneLanes.of(lane_map, plane) if lane_map is not None else None
    plan = vh._plan_figure(drive, tracks, grid, plane, lanes_pl, lane_map, colours, max_points, t0)
    lateral = vh._lateral_figure(drive, tracks, plane, colours, max_points, t0)
    ref = drive.reference if drive.reference is not None and len(drive.reference.t_s) else None
    ref_dist = None
    if ref is not None:
        _, _, _, dist = reference_grid(ref, plane)
        ridx = vh.decimation_index(len(ref.t_s), max_points)
        ref_dist = {"t": vh._r(ref.t_s[ridx] - t0, 3), "d": vh._r(dist[ridx], 2)}
    t_end = max(float(np.nanmax(t.track.t_s)) for t in tracks if len(t.track)) - t0 if starts else 0.0
    figs = {k: json.loads(f.to_json(validate=False)) for k, f in (("plan", plan), ("lateral", lateral))}
    return {
        "t0_unix_s": t0, "t_end_s": round(t_end, 3), "tracks": cursor, "track_names": [t.name for t in tracks],
        "figures": figs, "cursor_traces": vh._cursor_trace_indices(plan), "ref_distance": ref_dist,
        "plane_note": "plan in the evaluation plane (a transverse Mercator on the reference)",
    }


# metric rows of the comparison table: (name, label, better) with better = "lower" | "higher" | "" (no direction)
METRIC_ROWS: tuple[tuple[str, str, str], ...] = (
    ("coverage", "coverage (share of reference epochs)", "higher"),
    ("lat_rms_m", "lateral rms [m]", "lower"),
    ("lat_p95_m", "lateral p95 [m]", "lower"),
    ("lat_max_m", "lateral max [m]", "lower"),
    ("lon_rms_m", "longitudinal rms [m]", "lower"),
    ("hz_rms_m", "horizontal rms [m]", "lower"),
    ("hz_p95_m", "horizontal p95 [m]", "lower"),
    ("within_1sigma", "within 1 sigma (share; 0.68 if honest)", ""),
    ("max_step_excess_m", "largest jump beyond the driven distance [m]", "lower"),
    ("cal_yaw_offset_dps", "learned yaw-rate offset [deg/s]", ""),
    ("cal_wheel_scale", "learned wheel scale", ""),
)
SEGMENT_STATS: tuple[tuple[str, str], ...] = (("lat_rms_m", "lateral rms [m]"), ("lat_p95_m", "lateral p95 [m]"), ("hz_rms_m", "horizontal rms [m]"))
TOLERANCE = 1e-9  # a change smaller than this is "same"


def judge(prev: float, cur: float, better: str) -> str:
    """'better' | 'worse' | 'same' | '' (no direction or a missing value)."""
    if not better or not (math.isfinite(prev) and math.isfinite(cur)):
        return ""
    d = cur - prev
    if abs(d) <= TOLERANCE * max(1.0, abs(prev)):
        return "same"
    return "better" if (d < 0) == (better == "lower") else "worse"


def metrics_table(current: StudioRun | None, previous: StudioRun | None) -> list[dict[str, Any]]:
    """Rows: metric, previous, current, change and whether it is better or worse; per-segment rows after the whole drive."""
    if current is None:
        return []
    cur, prev = current.metrics, previous.metrics if previous is not None else {}
    rows = []

    def add(name: str, label: str, better: str, group: str) -> None:
        c = cur.get(name, math.nan)
        p = prev.get(name, math.nan)
        if not math.isfinite(c) and not math.isfinite(p):
            return
        rows.append({"metric": name, "label": label, "group": group, "previous": p, "current": c,
                     "change": c - p if math.isfinite(c) and math.isfinite(p) else math.nan, "verdict": judge(p, c, better)})

    for name, label, better in METRIC_ROWS:
        add(name, label, better, "whole drive")
    from rtkdr.sweep.metrics import slug

    for label in current.segment_metrics:
        for stat, text in SEGMENT_STATS:
            add(f"seg_{slug(label)}_{stat}", f"{label}: {text}", "lower", f"segment {label}")
    return clean(rows)

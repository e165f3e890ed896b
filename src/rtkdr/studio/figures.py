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

from rtkdr.eval.metrics import MAX_GAP_S, error_series, reference_grid
from rtkdr.io.drive import Drive
from rtkdr.studio.plotdata import (  # noqa: F401 - re-exported: the page's data helpers live there
    COLOUR_KEY,
    CURRENT,
    CURSOR_POINTS,
    LOD_POINTS,
    MARKER_POINTS,
    PREVIOUS,
    TRACK_COLOURS,
    _minmax_index,
    _per_point_keys,
    decimate_trace,
    lod_figure,
    pack,
    recolour,
)
from rtkdr.studio.recording import StudioRun
from rtkdr.viewer import html as vh
from rtkdr.viewer.matching import PlaneLanes
from rtkdr.viewer.tracks import ViewTrack, default_tracks


def clean(obj: Any) -> Any:
    """JSON-safe: nan/inf -> None, numpy scalars -> Python, tuples -> lists."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return clean(obj.tolist())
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
    """The internal-variables panel (plotly JSON, each trace's min/max per bucket: :func:`lod_figure`): built on demand."""
    tracks = studio_tracks(drive, current, previous)
    starts = [float(np.nanmin(t.track.t_s)) for t in tracks if len(t.track)]
    t0 = min(starts) if starts else 0.0
    fig = lod_figure(json.loads(vh._internals_figure(drive, tracks, vh._colours(tracks), max_points, t0).to_json(validate=False)), minmax=True)
    # the time cursor is drawn over the plot by the page (static/plots.js), not as the viewer's shape
    fig["layout"]["shapes"] = [sh for sh in fig["layout"].get("shapes", []) if sh.get("name") != "cursor"]
    return fig


_FULL: dict[tuple, dict[str, Any]] = {}  # the full-resolution plans of the latest views, for plan_detail (two kept)
# the caches here are keyed by id(drive): the drive is held so that no other object can take its id while they are
_KEEP: dict[int, Drive] = {}


def _full_key(drive: Drive, current: StudioRun | None, previous: StudioRun | None) -> tuple:
    _KEEP[id(drive)] = drive
    return (id(drive), current.run_id if current is not None else 0, previous.run_id if previous is not None else 0)


def plan_detail(drive: Drive, current: StudioRun | None, previous: StudioRun | None, x_m: tuple[float, float], y_m: tuple[float, float],
                n_max: int = LOD_POINTS, lane_map=None) -> dict[str, Any]:
    """The plan's traces inside a window (plane metres) at full resolution, each decimated to n_max: {trace index: x/y/customdata}.

    A point just outside the window is kept on each side of a run inside it, so lines reach the window's edge."""
    key = _full_key(drive, current, previous)
    full = _FULL.get(key)
    if full is None:  # built at the first zoom, not at every view
        args = _PLAN_ARGS.get(key)
        if args is None:
            view_payload(drive, current, previous, lane_map=lane_map)
            args = _PLAN_ARGS[key]
        full = _FULL[key] = _plan_dict(*args)
        while len(_FULL) > 2:
            _FULL.pop(next(iter(_FULL)))
    out: dict[str, Any] = {}
    for i, tr in enumerate(full["data"]):
        x, y = tr.get("x"), tr.get("y")
        sent = min(n_max, MARKER_POINTS) if str(tr.get("mode", "lines")) == "markers" else n_max  # what the overview holds
        if not isinstance(x, list) or not isinstance(y, list) or len(x) <= sent or (tr.get("name") or "").startswith("cursor:"):
            continue
        xs = np.asarray([math.nan if v is None else v for v in x], dtype=float)
        ys = np.asarray([math.nan if v is None else v for v in y], dtype=float)
        inside = (xs >= x_m[0]) & (xs <= x_m[1]) & (ys >= y_m[0]) & (ys <= y_m[1])
        near = inside | np.concatenate([inside[1:], [False]]) | np.concatenate([[False], inside[:-1]]) | ~np.isfinite(xs)
        sel = np.flatnonzero(near)
        cut = {k: [tr[k][j] for j in sel.tolist()] for k in _per_point_keys(tr, len(x))}
        t = decimate_trace({**tr, **cut}, n_max)
        out[str(i)] = {k: pack(t[k]) if k in ("x", "y", "customdata") else t[k] for k in _per_point_keys(t, len(t["x"]))}
    return {"traces": out, "points": n_max}


_STATIC: dict[tuple, Any] = {}  # per drive: what no run changes (the lanes' traces, GNSS-only's lateral error)


def _lane_traces(drive: Drive, lane_map, plane) -> list[dict[str, Any]]:
    key = ("lanes", id(drive), id(lane_map))
    if key not in _STATIC:
        # the lane part of the viewer's plan alone: its own traces, legend group "map"
        tracks = default_tracks(drive, [])
        grid = {vt.name: plane.to_grid(vt.track.lat_deg, vt.track.lon_deg) for vt in tracks}
        fig = vh._plan_figure(drive, tracks, grid, plane, PlaneLanes.of(lane_map, plane), lane_map, vh._colours(tracks), 1, 0.0)
        _STATIC[key] = [t for t in json.loads(fig.to_json(validate=False))["data"] if t.get("legendgroup") == "map"]
    return _STATIC[key]


def _lateral_trace(vt: ViewTrack, ref, plane, colour: str, max_points: int, t0: float) -> dict[str, Any]:
    """One track's lateral-error trace as rtkdr.viewer.html._lateral_figure draws it (the same dict; built without
    plotly's per-value validation, a third of a view's time on a long drive)."""
    import html as html_lib

    s = error_series(vt.track, ref, plane)  # ref: the drive's Reference
    idx = vh.decimation_index(len(s.t_s), max_points)
    return {"customdata": vh._r(s.t_s[idx] - t0, 3),
            "hovertemplate": html_lib.escape(vt.name) + "<br>%{x} m, t %{customdata} s<br>lateral %{y} m<extra></extra>",
            "line": {"color": colour, "width": 1.3}, "marker": {"color": colour, "size": 3},
            "mode": "markers" if vt.role == "rtk" else "lines", "name": vt.name,
            "x": vh._r(s.distance_m[idx], 2), "y": vh._r(s.lateral_m[idx], 3), "type": "scatter"}


def _lateral(drive: Drive, tracks: list[ViewTrack], plane, colours: dict[str, str], max_points: int, t0: float,
             current: StudioRun | None, previous: StudioRun | None) -> dict[str, Any]:
    """The viewer's lateral-error figure, assembled: its layout (the segments' shading) once per drive, each track's
    trace once per run (a run keeps its error series when it becomes the baseline: renamed and recoloured, not rebuilt)."""
    import html as html_lib

    ref = next((vt for vt in tracks if vt.role == "reference"), None)
    others = [vt for vt in tracks if vt.role != "reference"]
    if ref is None or not others:
        return json.loads(vh._lateral_figure(drive, tracks, plane, colours, max_points, t0).to_json(validate=False))
    lkey = ("lateral layout", id(drive), t0)
    if lkey not in _STATIC:
        _STATIC[lkey] = json.loads(vh._lateral_figure(drive, [ref], plane, colours, max_points, t0).to_json(validate=False))["layout"]
    runs = {CURRENT: current, PREVIOUS: previous}
    data: list[dict[str, Any]] = []
    for vt in others:
        run = runs.get(vt.name)
        key = ("lateral", id(drive), run.run_id if run is not None else vt.name, t0, max_points)
        got = _STATIC.get(key)
        if got is None:
            got = _lateral_trace(vt, drive.reference, plane, colours[vt.name], max_points, t0)
            _STATIC[key] = got
            runs_kept = [k for k in _STATIC if k[0] == "lateral" and k[1] == id(drive) and isinstance(k[2], int)]
            for old in runs_kept[:-4]:  # the last few runs' traces kept
                _STATIC.pop(old)
        tr = dict(got, name=vt.name, line=dict(got.get("line", {}), color=colours[vt.name]),
                  marker=dict(got.get("marker", {}), color=colours[vt.name]))
        tmpl = str(got.get("hovertemplate", ""))
        tr["hovertemplate"] = html_lib.escape(vt.name) + tmpl[tmpl.find("<br>"):] if "<br>" in tmpl else tmpl
        data.append(tr)
    return {"data": data, "layout": json.loads(json.dumps(_STATIC[lkey]))}


_PLAN_ARGS: dict[tuple, tuple] = {}  # what plan_detail needs to build the full-resolution plan of a view


def _own(t: dict[str, Any]) -> dict[str, Any]:
    """A trace whose style dicts are its own (recolour writes into them; the parts kept between views stay as built)."""
    return {k: (dict(v) if k in ("line", "marker") and isinstance(v, dict) else v) for k, v in t.items()}


def _plan_dict(drive: Drive, tracks: list[ViewTrack], grid, plane, colours, t0: float, lane_map, max_points: int,
               run_ids: dict[str, int] | None = None) -> dict[str, Any]:
    """The viewer's plan (each trace decimated to max_points), the lanes under it, in the studio's colours.

    Assembled in the viewer's trace order from parts kept between views: the drive's own (segments, fixes by type, the
    reference, GNSS only) once per drive, a run's line once per run (renamed and recoloured when it becomes the
    baseline), the current run's trust markers once per run."""
    import dataclasses
    import html as html_lib

    fixed = [vt for vt in tracks if vt.role in ("reference", "rtk")]
    runs = [vt for vt in tracks if vt.role not in ("reference", "rtk")]
    if not fixed:  # neither a reference nor GNSS: nothing to keep between views, the viewer's plan whole
        plan = json.loads(vh._plan_figure(drive, tracks, grid, plane, None, None, colours, max_points, t0).to_json(validate=False))
        if lane_map is not None:
            plan["data"] = _lane_traces(drive, lane_map, plane) + plan["data"]
        return recolour(plan)
    skey = ("plan", id(drive), tuple(vt.name for vt in fixed), t0, max_points)
    if skey not in _STATIC:
        _STATIC[skey] = json.loads(vh._plan_figure(drive, fixed, grid, plane, None, None, colours, max_points, t0).to_json(validate=False))
    base = _STATIC[skey]
    names = {vt.name for vt in fixed}
    pre = [t for t in base["data"] if t.get("name") not in names and not str(t.get("name", "")).startswith("cursor:")]
    lines = [t for t in base["data"] if t.get("name") in names]
    cursors = [t for t in base["data"] if str(t.get("name", "")).startswith("cursor:")]
    trust: list[dict[str, Any]] = []
    run_lines, run_cursors = [], []
    for vt in runs:
        rid = (run_ids or {}).get(vt.name)
        if rid is None:  # not a studio run: built every time
            rid = -1
        key = ("plan run", id(drive), rid, t0, max_points)
        kept_run = _STATIC.get(key) if rid >= 0 else None
        # a run drawn as the current one (with its trust markers) serves as the baseline too (its line alone)
        if kept_run is None or (vt.has_trust and not kept_run[0]):
            bare = dataclasses.replace(drive, segments=[], gnss=drive.gnss if vt.has_trust else [])
            kept_run = (vt.has_trust, json.loads(vh._plan_figure(bare, [vt], {vt.name: grid[vt.name]}, plane, None, None, colours,
                                                                 max_points, t0).to_json(validate=False))["data"])
            _STATIC[key] = kept_run
            kept = [k for k in _STATIC if k[0] == "plan run" and k[1] == id(drive)]
            for old in kept[:-4]:  # the last few runs' parts kept
                _STATIC.pop(old)
        for t in kept_run[1]:
            name = str(t.get("name", ""))
            if name.startswith(("GNSS trusted", "GNSS not trusted")):
                if vt.has_trust:
                    trust.append(t)
            elif name.startswith("cursor:"):
                run_cursors.append(dict(t, name="cursor:" + vt.name, hovertemplate=f"cursor: {html_lib.escape(vt.name)}<extra></extra>"))
            elif not name.startswith("GNSS fix"):
                tmpl = str(t.get("hovertemplate", ""))
                run_lines.append(dict(t, name=vt.name, hovertemplate=html_lib.escape(vt.name) + tmpl[tmpl.find("<br>"):] if "<br>" in tmpl else tmpl))
    plan = {"data": [_own(t) for t in pre + trust + lines + run_lines + cursors + run_cursors], "layout": json.loads(json.dumps(base["layout"]))}
    if lane_map is not None:  # the lanes under everything, as rtkdr view draws them; built once per drive
        plan["data"] = _lane_traces(drive, lane_map, plane) + plan["data"]
    return recolour(plan)


def view_payload(drive: Drive, current: StudioRun | None, previous: StudioRun | None, max_points: int = 10**9,
                 lane_map=None) -> dict[str, Any]:
    """The plan and lateral figures (plotly JSON, level of detail: :func:`lod_figure`) and the cursor data, built as
    ``rtkdr view`` builds its page; the full-resolution plan is kept for :func:`plan_detail`.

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
        idx = vh.decimation_index(len(vt.track), min(max_points, CURSOR_POINTS))
        gap_s = max(MAX_GAP_S, 3.0 * vh._median_dt(vt.track.t_s[idx]))
        cursor.append({"name": vt.name, "t": pack(vh._r(vt.track.t_s[idx] - t0, 3)), "x": pack(vh._r(e[idx], 2)), "y": pack(vh._r(n[idx], 2)),
                       "gap_s": round(gap_s, 3)})
    run_ids = {name: r.run_id for name, r in ((CURRENT, current), (PREVIOUS, previous)) if r is not None}
    _PLAN_ARGS[_full_key(drive, current, previous)] = (drive, tracks, grid, plane, colours, t0, lane_map, 10**9, run_ids)
    while len(_PLAN_ARGS) > 2:
        _PLAN_ARGS.pop(next(iter(_PLAN_ARGS)))
    lateral = _lateral(drive, tracks, plane, colours, max_points, t0, current, previous)
    ref = drive.reference if drive.reference is not None and len(drive.reference.t_s) else None
    ref_dist = None
    if ref is not None:
        _, _, _, dist = reference_grid(ref, plane)
        ridx = vh.decimation_index(len(ref.t_s), min(max_points, CURSOR_POINTS))
        ref_dist = {"t": pack(vh._r(ref.t_s[ridx] - t0, 3)), "d": pack(vh._r(dist[ridx], 2))}
    t_end = max(float(np.nanmax(t.track.t_s)) for t in tracks if len(t.track)) - t0 if starts else 0.0
    # the plan built at the level of detail (the viewer decimates each trace); full resolution at a zoom (plan_detail)
    full = {"plan": _plan_dict(drive, tracks, grid, plane, colours, t0, lane_map, min(max_points, LOD_POINTS), run_ids),
            "lateral": recolour(lateral)}
    figs = {"plan": lod_figure(full["plan"]), "lateral": lod_figure(full["lateral"], minmax=True)}
    for f in figs.values():  # sized by the page (studio.css), so the layout holds from 1024 x 768 up and through a resize
        f["layout"].pop("height", None)
        f["layout"]["autosize"] = True
        # the time cursor is drawn over the plot by the page (static/plots.js): the viewer's cursor shape would need a redraw
        f["layout"]["shapes"] = [sh for sh in f["layout"].get("shapes", []) if sh.get("name") != "cursor"]
    return {
        "t0_unix_s": t0, "t_end_s": round(t_end, 3), "tracks": cursor, "track_names": [t.name for t in tracks],
        "figures": figs, "cursor_traces": [i for i, t in enumerate(full["plan"]["data"]) if (t.get("name") or "").startswith("cursor:")], "ref_distance": ref_dist,
        "plane_note": "plan in the evaluation plane (a transverse Mercator on the reference)",
        "colour_key": [{"meaning": m, "colour": c} for m, c in COLOUR_KEY],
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

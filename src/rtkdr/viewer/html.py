"""The 2D viewer: one standalone, offline HTML page (plotly with its JS inlined).

Panels (stable DOM ids, for people and for browser tests):

``div#plan``       the plan in metres, in the drive's plane (``east_m``, ``north_m``),
                   equal axis scaling: up to 4 tracks, GNSS fixes by fix type and
                   by the estimator's trust decision, tunnel/outage/multipath
                   segments, HD lanes; one marker trace ``cursor:<track>`` per track
``div#lateral``    lateral error [m] of every track against the reference, along
                   the reference's cumulative distance [m]
``div#internals``  the fused track's internal variables against time
``div#lanes``      lane of each track against time (only with a lane map)
``input#cursor``   the time cursor [s since the page's t0]: moves every marker
                   and the vertical lines of the other panels
``div#readout``    the values at the cursor

Times on the page are seconds since ``t0`` (the earliest sample shown, unix
seconds in ``data-t0-unix``). Long traces are decimated for drawing (at most
``max_points`` per trace; the page says which).
"""

from __future__ import annotations

import html as html_lib
import json
import math
from importlib import resources
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

try:
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
except ImportError as exc:  # an optional dependency: say which extra brings it
    raise ImportError(f"the viewer and the report need plotly: pip install 'rtkdr[viewer]' ({exc})") from exc

from rtkdr.core.types import Fix
from rtkdr.core.units import RAD_TO_DEG
from rtkdr.eval.metrics import MAX_GAP_S, error_series, reference_grid
from rtkdr.io.drive import Drive
from rtkdr.io.projection import Plane, fix_latlon
from rtkdr.io.track import Track
from rtkdr.viewer.lanes import LaneMap
from rtkdr.viewer.matching import NO_LANE, LaneMatch, PlaneLanes, match_lanes
from rtkdr.viewer.tracks import ViewTrack

MAX_POINTS = 20_000  # per drawn trace; beyond this a trace is decimated
MAX_TRACKS = 4  # the paper's viewer: up to 4 positions at once
CURSOR_STEP_S = 0.05
SHADED_LABELS = {"tunnel": "rgba(90,90,90,0.35)", "outage": "rgba(150,150,150,0.30)", "multipath": "rgba(240,140,40,0.30)"}
ROLE_COLOURS = {"reference": "#222222", "rtk": "#d62728", "fused": "#1f77b4", "other": "#2ca02c"}
OTHER_COLOURS = ("#2ca02c", "#9467bd", "#8c564b")
FIX_STYLE = {  # NMEA GGA quality code -> (label, colour)
    0: ("0 invalid", "#7f7f7f"),
    1: ("1 single", "#d62728"),
    2: ("2 DGNSS", "#ff7f0e"),
    4: ("4 RTK fixed", "#2ca02c"),
    5: ("5 RTK float", "#bcbd22"),
    6: ("6 dead reckoning", "#8c564b"),
}
MODE_ORDER = ("init", "dr", "blend", "gnss")
# (Track attribute, axis title, factor to the shown unit)
INTERNALS: tuple[tuple[str, str, float], ...] = (
    ("slope_rad", "slope [deg]", RAD_TO_DEG),
    ("yaw_offset_rps", "yaw-rate offset [deg/s]", RAD_TO_DEG),
    ("mount_pitch_rad", "mount pitch [deg]", RAD_TO_DEG),
    ("validation_error_m", "validation error [m]", 1.0),
    ("h_std_m", "DR error estimate h_std [m]", 1.0),
)
PLOTLY_CONFIG = {"displaylogo": False, "responsive": True, "scrollZoom": True}


@dataclass(frozen=True)
class View:
    """A built viewer: the page fragment (no plotly.js) and what it found."""

    body_html: str
    trace_counts: dict[str, int]
    lane_matches: tuple[LaneMatch, ...]
    notes: tuple[str, ...]
    t0_unix_s: float = math.nan
    track_names: tuple[str, ...] = field(default_factory=tuple)


def view_plane(drive: Drive) -> Plane:
    """The evaluation plane (centred on the reference), else a TM centred on the GNSS fixes."""
    from rtkdr.eval import evaluation_plane

    if drive.reference is not None and len(drive.reference.t_s):
        return evaluation_plane(drive)
    return Plane.for_drive("tm", *fix_latlon(drive.gnss))


def decimation_index(n: int, max_points: int) -> np.ndarray:
    """Indices of at most ``max_points`` evenly spread samples of n (first and last kept)."""
    if n <= max_points:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(int))


def change_index(values: np.ndarray) -> np.ndarray:
    """Indices where a categorical series changes (plus the first and last): a lossless step trace."""
    n = len(values)
    if n == 0:
        return np.arange(0)
    v = np.asarray(values, dtype=object)
    idx = np.flatnonzero(np.concatenate([[True], v[1:] != v[:-1]]))
    return np.unique(np.concatenate([idx, idx[1:] - 1, [n - 1]]))


def _r(a: np.ndarray, nd: int) -> list:
    """Rounded floats for JSON; nan -> None (a gap in plotly, null in JS)."""
    a = np.asarray(a, dtype=float)
    return [None if not math.isfinite(v) else round(v, nd) for v in a.tolist()]


def _gaps(t: np.ndarray, x: np.ndarray, y: np.ndarray, max_gap_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Insert a nan between samples further apart than max_gap_s, so lines do not bridge outages."""
    if len(t) < 2:
        return t, x, y
    cut = np.flatnonzero(np.diff(t) > max_gap_s) + 1
    nan = np.full(len(cut), math.nan)
    return (np.insert(t, cut, nan), np.insert(x, cut, nan), np.insert(y, cut, nan))


def _segment_mask(t_s: np.ndarray, drive: Drive, label: str) -> np.ndarray:
    m = np.zeros(len(t_s), bool)
    for seg in drive.segments:
        if seg.label == label:
            m |= (t_s >= seg.t_start_s) & (t_s <= seg.t_end_s)
    return m


def _masked_runs(x: np.ndarray, y: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x, y inside the mask with nan between separate runs."""
    xs = np.where(mask, x, math.nan)
    ys = np.where(mask, y, math.nan)
    keep = mask | np.concatenate([[False], mask[:-1]])  # one nan after each run ends
    return xs[keep], ys[keep]


def _trust_of_fixes(fix_t: np.ndarray, track: Track) -> tuple[np.ndarray, np.ndarray]:
    """The estimator's trust decision for each fix: the first track step at/after the fix time.

    The engine handles a fix at the first speed-sensor step that passes its
    time, so that step's ``gnss_trusted`` / ``gnss_reject_reason`` are the
    decision about it. Fixes after the track's end get ``None``.
    """
    j = np.searchsorted(track.t_s, fix_t, side="left")
    ok = j < len(track.t_s)
    jj = np.clip(j, 0, max(len(track.t_s) - 1, 0))
    trusted = np.where(ok, track.gnss_trusted[jj] if len(track.t_s) else False, False)
    reason = np.where(ok, track.gnss_reject_reason[jj] if len(track.t_s) else "", "")
    return trusted.astype(bool) & ok, np.where(ok, reason, None)


def build_view(
    drive: Drive,
    tracks: list[ViewTrack],
    lane_map: LaneMap | None = None,
    max_points: int = MAX_POINTS,
) -> View:
    """Build the viewer for ``drive`` with up to 4 ``tracks`` (reference first if present).

    Positions are drawn in the plane of :func:`view_plane`; lateral errors come
    from :func:`rtkdr.eval.error_series`; lane matching (with a map) from
    :func:`rtkdr.viewer.matching.match_lanes`.
    """
    if not tracks:
        raise ValueError("nothing to view: no tracks")
    if len(tracks) > MAX_TRACKS:
        raise ValueError(f"at most {MAX_TRACKS} tracks at once (got {len(tracks)}: {', '.join(t.name for t in tracks)})")
    names = [t.name for t in tracks]
    if len(set(names)) != len(names):
        raise ValueError(f"track names must differ: {', '.join(names)}")
    plane = view_plane(drive)
    ref = drive.reference if drive.reference is not None and len(drive.reference.t_s) else None
    starts = [float(np.nanmin(t.track.t_s)) for t in tracks if len(t.track)]
    t0 = min(starts) if starts else 0.0
    notes: list[str] = []
    colours = _colours(tracks)

    # --- positions in the plane, decimated once and shared by the plan and the cursor
    cursor_data = []
    grid = {}
    for vt in tracks:
        e, n = plane.to_grid(vt.track.lat_deg, vt.track.lon_deg)
        grid[vt.name] = (e, n)
        idx = decimation_index(len(vt.track), max_points)
        if len(idx) < len(vt.track):
            notes.append(f"{vt.name}: {len(vt.track)} samples drawn as {len(idx)} (every ~{len(vt.track) / len(idx):.1f}th)")
        gap_s = max(MAX_GAP_S, 3.0 * _median_dt(vt.track.t_s[idx]))  # decimation widens the sample spacing
        cursor_data.append({"name": vt.name, "t": _r(vt.track.t_s[idx] - t0, 3), "x": _r(e[idx], 2), "y": _r(n[idx], 2),
                            "gap_s": round(gap_s, 3),
                            "mode": [str(m) for m in vt.track.mode[idx]] if vt.role != "reference" else None})

    lanes_pl = PlaneLanes.of(lane_map, plane) if lane_map is not None else None
    lane_matches: list[LaneMatch] = []
    if lanes_pl is not None and ref is not None:
        for vt in tracks:
            if vt.role != "reference":
                lane_matches.append(match_lanes(vt.track, ref, lanes_pl, plane, vt.name))
    elif lanes_pl is not None:
        notes.append("a lane map but no reference: no lane matching")

    plan = _plan_figure(drive, tracks, grid, plane, lanes_pl, lane_map, colours, max_points, t0)
    ref_dist = None
    if ref is not None:
        _, _, _, dist = reference_grid(ref, plane)
        ridx = decimation_index(len(ref.t_s), max_points)
        ref_dist = {"t": _r(ref.t_s[ridx] - t0, 3), "d": _r(dist[ridx], 2)}
    lateral = _lateral_figure(drive, tracks, plane, colours, max_points, t0)
    internals = _internals_figure(drive, tracks, colours, max_points, t0)
    figures = {"plan": plan, "lateral": lateral, "internals": internals}
    if lanes_pl is not None and lane_matches:
        figures["lanes"] = _lanes_figure(lane_matches, colours, t0)

    t_end = max(float(np.nanmax(t.track.t_s)) for t in tracks if len(t.track)) - t0 if starts else 0.0
    payload = {
        "t0_unix_s": t0, "t_end_s": round(t_end, 3), "tracks": cursor_data,
        "follow": next((vt.name for vt in tracks if vt.role == "fused"), tracks[-1].name),
        "ref_distance": ref_dist, "cursor_traces": {"plan": _cursor_trace_indices(plan)},
        "shape_panels": [k for k in figures if k != "plan"],
        "lanes": _lane_cursor_data(lane_matches, t0) if lane_matches else None,
    }
    body = _body_html(drive, tracks, figures, payload, lane_matches, notes, t0, t_end, max_points)
    counts = {k: len(f.data) for k, f in figures.items()}
    return View(body, counts, tuple(lane_matches), tuple(notes), t0, tuple(names))


def _colours(tracks: list[ViewTrack]) -> dict[str, str]:
    out = {}
    others = iter(OTHER_COLOURS)
    for vt in tracks:
        out[vt.name] = ROLE_COLOURS[vt.role] if vt.role in ("reference", "rtk", "fused") else next(others)
    # a second "fused" (two runs compared) must not share the colour
    seen = set()
    for vt in tracks:
        if out[vt.name] in seen:
            out[vt.name] = next(others)
        seen.add(out[vt.name])
    return out


def _cursor_trace_indices(fig: go.Figure) -> list[int]:
    return [i for i, tr in enumerate(fig.data) if (tr.name or "").startswith("cursor:")]


def _plan_figure(drive, tracks, grid, plane, lanes_pl, lane_map, colours, max_points, t0) -> go.Figure:
    fig = go.Figure()
    # HD lanes under everything
    if lanes_pl is not None:
        xs: list = []
        ys: list = []
        for lane in lanes_pl.lanes:
            polys = getattr(lane.polygon, "geoms", [lane.polygon])
            for poly in polys:
                x, y = poly.exterior.xy
                xs += list(x) + [None]
                ys += list(y) + [None]
        fig.add_trace(go.Scatter(x=_r(np.array(xs, dtype=float), 2), y=_r(np.array(ys, dtype=float), 2), mode="lines",
                                 fill="toself", fillcolor="rgba(120,160,220,0.12)", line=dict(color="rgba(120,160,220,0.5)", width=0.5),
                                 name="lanes", hoverinfo="skip", legendgroup="map"))
        cx: list = []
        cy: list = []
        labels: list = []
        for lane in lanes_pl.lanes:
            x, y = lane.centreline.xy
            mid = len(x) // 2
            cx.append(x[mid])
            cy.append(y[mid])
            labels.append(lane.lane_id)
        fig.add_trace(go.Scatter(x=_r(np.array(cx), 2), y=_r(np.array(cy), 2), mode="text", text=labels, name="lane ids",
                                 textfont=dict(color="rgba(60,90,150,0.8)", size=10), hoverinfo="skip", legendgroup="map"))
        for style, dash in (("solid", "solid"), ("dashed", "dash")):
            bx: list = []
            by: list = []
            for b in lane_map.boundaries:
                if b.style == style:
                    e, n = plane.to_grid(b.lat_deg, b.lon_deg)
                    bx += list(e) + [math.nan]
                    by += list(n) + [math.nan]
            if bx:
                fig.add_trace(go.Scatter(x=_r(np.array(bx), 2), y=_r(np.array(by), 2), mode="lines", name=f"boundary ({style})",
                                         line=dict(color="#555555", width=1, dash=dash), hoverinfo="skip", legendgroup="map"))
    # shaded segments: the reference (else the first track) drawn thick inside them
    base = next((vt for vt in tracks if vt.role == "reference"), tracks[0])
    be, bn = grid[base.name]
    for label, colour in SHADED_LABELS.items():
        mask = _segment_mask(base.track.t_s, drive, label)
        if mask.any():
            x, y = _masked_runs(be, bn, mask)
            idx = decimation_index(len(x), max_points)
            fig.add_trace(go.Scatter(x=_r(x[idx], 2), y=_r(y[idx], 2), mode="lines", name=f"segment: {label}",
                                     line=dict(color=colour, width=16), hoverinfo="name", legendgroup="segments"))
    # GNSS fixes by fix type
    fixes = [g for g in drive.gnss if math.isfinite(g.lat_deg) and math.isfinite(g.lon_deg)]
    if fixes:
        ft = np.array([g.t_s for g in fixes])
        fe, fn = plane.fixes_to_grid(fixes)
        fq = np.array([int(g.fix) for g in fixes])
        for q in sorted(set(fq.tolist())):
            m = np.flatnonzero(fq == q)
            m = m[decimation_index(len(m), max_points)]
            label, colour = FIX_STYLE.get(q, (f"{q} other", "#17becf"))
            fig.add_trace(go.Scatter(x=_r(fe[m], 2), y=_r(fn[m], 2), mode="markers", name=f"GNSS fix {label}",
                                     marker=dict(color=colour, size=4, symbol="circle" if q != Fix.NONE else "x"),
                                     customdata=_r(ft[m] - t0, 3), hovertemplate="fix " + label + "<br>t %{customdata} s<extra></extra>",
                                     legendgroup="gnss"))
        trust_src = next((vt for vt in tracks if vt.has_trust), None)
        if trust_src is not None:
            trusted, reason = _trust_of_fixes(ft, trust_src.track)
            for name, sel, sym, colour in (("trusted", trusted, "circle-open", "#2ca02c"), ("not trusted", ~trusted & (reason != None), "x-thin-open", "#d62728")):  # noqa: E711
                m = np.flatnonzero(sel)
                m = m[decimation_index(len(m), max_points)]
                fig.add_trace(go.Scatter(x=_r(fe[m], 2), y=_r(fn[m], 2), mode="markers", name=f"GNSS {name} ({trust_src.name})",
                                         marker=dict(color=colour, size=7, symbol=sym, line=dict(width=0.8, color=colour)), opacity=0.7,
                                         customdata=np.column_stack([_r(ft[m] - t0, 3), [str(r or "applied") for r in reason[m]]]) if len(m) else None,
                                         hovertemplate="GNSS " + name + "<br>t %{customdata[0]} s<br>%{customdata[1]}<extra></extra>",
                                         legendgroup="trust"))
    # the tracks
    for vt in tracks:
        e, n = grid[vt.name]
        t = vt.track.t_s
        idx = decimation_index(len(t), max_points)
        tt, x, y = _gaps(t[idx] - t0, e[idx], n[idx], max(MAX_GAP_S, 3.0 * _median_dt(t[idx])))
        style = dict(color=colours[vt.name], width=2.5 if vt.role == "reference" else 1.5, dash="dot" if vt.role == "rtk" else "solid")
        fig.add_trace(go.Scatter(x=_r(x, 2), y=_r(y, 2), mode="lines", name=vt.name, line=style, customdata=_r(tt, 3),
                                 hovertemplate=html_lib.escape(vt.name) + "<br>t %{customdata} s<br>E %{x} m, N %{y} m<extra></extra>",
                                 meta={"role": vt.role}))
    # one cursor marker per track, last so they are drawn on top
    for vt in tracks:
        fig.add_trace(go.Scatter(x=[None], y=[None], mode="markers", name=f"cursor:{vt.name}", showlegend=False,
                                 marker=dict(color=colours[vt.name], size=13, symbol="diamond" if vt.role == "reference" else "circle",
                                             line=dict(color="white", width=1.5)),
                                 hovertemplate=f"cursor: {html_lib.escape(vt.name)}<extra></extra>"))
    fig.update_layout(
        template="plotly_white", height=620, margin=dict(l=60, r=10, t=30, b=40), uirevision="plan",
        xaxis=dict(title="east [m]", zeroline=False), yaxis=dict(title="north [m]", scaleanchor="x", scaleratio=1, zeroline=False),
        legend=dict(orientation="v", x=1.01, y=1, font=dict(size=11)), title=dict(text="plan (drive's plane, metres)", font=dict(size=13)),
    )
    return fig


def _median_dt(t: np.ndarray) -> float:
    return float(np.median(np.diff(t))) if len(t) > 1 else 0.0


def _shade_segments(fig: go.Figure, drive: Drive, x_of_t, t0: float) -> None:
    """Shade tunnel/outage/multipath segments as vertical bands (x from t via ``x_of_t``)."""
    # a tunnel is usually an outage too: their labels go to different corners so both stay readable
    corners = {label: pos for label, pos in zip(SHADED_LABELS, ("top left", "bottom left", "top right"))}
    for seg in drive.segments:
        colour = SHADED_LABELS.get(seg.label)
        if colour is None:
            continue
        x0, x1 = x_of_t(seg.t_start_s - t0), x_of_t(seg.t_end_s - t0)
        if math.isfinite(x0) and math.isfinite(x1):
            fig.add_vrect(x0=x0, x1=x1, fillcolor=colour.replace("0.3", "0.15"), line_width=0, layer="below",
                          annotation_text=seg.label, annotation_position=corners[seg.label], annotation_font_size=10)


def _cursor_shape(fig: go.Figure) -> None:
    # the vertical time cursor: the LAST shape of each time panel, moved by the page script
    fig.add_shape(type="line", x0=0, x1=0, xref="x", y0=0, y1=1, yref="paper", line=dict(color="#e377c2", width=1.5), name="cursor")


def _lateral_figure(drive, tracks, plane, colours, max_points, t0) -> go.Figure:
    fig = go.Figure()
    ref = drive.reference
    if ref is None or len(ref.t_s) == 0:
        fig.add_annotation(text="no reference.csv: no lateral error", showarrow=False, xref="paper", yref="paper", x=0.5, y=0.5)
    else:
        for vt in tracks:
            if vt.role == "reference":
                continue
            s = error_series(vt.track, ref, plane)
            idx = decimation_index(len(s.t_s), max_points)
            fig.add_trace(go.Scatter(x=_r(s.distance_m[idx], 2), y=_r(s.lateral_m[idx], 3), name=vt.name,
                                     mode="markers" if vt.role == "rtk" else "lines",
                                     marker=dict(size=3, color=colours[vt.name]), line=dict(width=1.3, color=colours[vt.name]),
                                     customdata=_r(s.t_s[idx] - t0, 3),
                                     hovertemplate=html_lib.escape(vt.name) + "<br>%{x} m, t %{customdata} s<br>lateral %{y} m<extra></extra>"))
        _, _, _, dist = reference_grid(ref, plane)
        rt = ref.t_s - t0
        _shade_segments(fig, drive, lambda t: float(np.interp(t, rt, dist)) if rt[0] <= t <= rt[-1] else math.nan, t0)
    _cursor_shape(fig)
    fig.update_layout(template="plotly_white", height=300, margin=dict(l=60, r=10, t=30, b=40), uirevision="lateral",
                      xaxis=dict(title="reference cumulative distance [m]"), yaxis=dict(title="lateral error [m] (+ left)"),
                      title=dict(text="lateral error against the reference", font=dict(size=13)))
    return fig


def _internals_figure(drive, tracks, colours, max_points, t0) -> go.Figure:
    diag = [vt for vt in tracks if vt.has_diagnostics]
    rows = len(INTERNALS) + 1
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True, vertical_spacing=0.025,
                        subplot_titles=[title for _, title, _ in INTERNALS] + ["mode"])
    if not diag:
        fig.add_annotation(text="no track with the estimator's diagnostics columns", showarrow=False, xref="paper", yref="paper", x=0.5, y=0.5)
    for k, vt in enumerate(diag):
        t = vt.track.t_s - t0
        idx = decimation_index(len(t), max_points)
        dash = "solid" if k == 0 else "dash"
        for row, (attr, title, f) in enumerate(INTERNALS, start=1):
            v = np.asarray(getattr(vt.track, attr), dtype=float) * f
            fig.add_trace(go.Scatter(x=_r(t[idx], 3), y=_r(v[idx], 5), mode="lines", name=f"{vt.name}: {title}",
                                     line=dict(color=colours[vt.name], width=1.2, dash=dash), legendgroup=vt.name, showlegend=False),
                          row=row, col=1)
        ci = change_index(vt.track.mode)
        fig.add_trace(go.Scatter(x=_r(t[ci], 3), y=[str(m) for m in vt.track.mode[ci]], mode="lines", line_shape="hv",
                                 name=f"{vt.name}: mode", line=dict(color=colours[vt.name], width=1.5, dash=dash), legendgroup=vt.name),
                      row=rows, col=1)
    fig.update_yaxes(type="category", categoryorder="array", categoryarray=list(MODE_ORDER), row=rows, col=1)
    fig.update_xaxes(title_text="t [s] since t0", row=rows, col=1)
    _shade_segments(fig, drive, lambda t: t, t0)
    _cursor_shape(fig)
    fig.update_annotations(font_size=11)
    fig.update_layout(template="plotly_white", height=150 * rows, margin=dict(l=60, r=10, t=30, b=40), uirevision="internals",
                      showlegend=True, legend=dict(orientation="h", y=-0.04))
    return fig


def _lanes_figure(matches: list[LaneMatch], colours, t0) -> go.Figure:
    fig = go.Figure()
    lanes_seen = sorted({str(x) for m in matches for x in (*m.reference_lane, *m.track_lane)} - {NO_LANE})
    order = ["(none)"] + lanes_seen
    m0 = matches[0]
    ci = change_index(m0.reference_lane)
    fig.add_trace(go.Scatter(x=_r(m0.t_s[ci] - t0, 3), y=[str(v) or "(none)" for v in m0.reference_lane[ci]], mode="lines",
                             line_shape="hv", name="reference", line=dict(color=ROLE_COLOURS["reference"], width=3)))
    for m in matches:
        ci = change_index(m.track_lane)
        fig.add_trace(go.Scatter(x=_r(m.t_s[ci] - t0, 3), y=[str(v) or "(none)" for v in m.track_lane[ci]], mode="lines",
                                 line_shape="hv", name=f"{m.track_name} ({_pct(m.rate)} same lane)",
                                 line=dict(color=colours.get(m.track_name, "#1f77b4"), width=1.5)))
    _cursor_shape(fig)
    fig.update_layout(template="plotly_white", height=220 + 14 * len(order), margin=dict(l=90, r=10, t=30, b=40), uirevision="lanes",
                      xaxis=dict(title="t [s] since t0"), yaxis=dict(title="lane", type="category", categoryorder="array", categoryarray=order),
                      title=dict(text="lane of each track at the reference epochs", font=dict(size=13)))
    return fig


def _lane_cursor_data(matches: list[LaneMatch], t0: float) -> dict:
    m0 = matches[0]
    ci = change_index(m0.reference_lane)
    out = {"reference": {"t": _r(m0.t_s[ci] - t0, 3), "lane": [str(v) for v in m0.reference_lane[ci]]}}
    for m in matches:
        ci = change_index(m.track_lane)
        out[m.track_name] = {"t": _r(m.t_s[ci] - t0, 3), "lane": [str(v) for v in m.track_lane[ci]]}
    return out


def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100.0 * x:.1f} %"


def lane_match_text(matches: tuple[LaneMatch, ...] | list[LaneMatch]) -> str:
    """One line: each track's lane-match rate against the reference."""
    return "; ".join(f"{m.track_name}: {_pct(m.rate)} of {m.n_reference_in_lane} reference epochs in a lane "
                     f"in the reference's lane" for m in matches)


def _fig_json(fig: go.Figure) -> str:
    # inside <script type="application/json">: "</" must not close the tag
    return fig.to_json(validate=False).replace("</", "<\\/")


def _body_html(drive, tracks, figures, payload, lane_matches, notes, t0, t_end, max_points) -> str:
    esc = html_lib.escape
    when = datetime.fromtimestamp(t0, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC") if t0 > 1e8 else f"t_s = {t0:.3f}"
    legend = " ".join(f'<span class="chip" data-track="{esc(vt.name)}" data-role="{vt.role}">{esc(vt.name)}</span>' for vt in tracks)
    notes_html = "".join(f"<li>{esc(n)}</li>" for n in notes)
    lane_line = (f'<p id="lane-match">Lane match (track in the reference\'s lane): {esc(lane_match_text(lane_matches))}</p>'
                 if lane_matches else "")
    panels = "\n".join(f'<div id="{k}" class="panel" data-panel="{k}"></div>' for k in figures)
    figs = "\n".join(f'<script type="application/json" id="fig-{k}">{_fig_json(f)}</script>' for k, f in figures.items())
    data = json.dumps(payload, allow_nan=False).replace("</", "<\\/")
    return f"""
<section id="rtkdr-viewer" data-drive="{esc(drive.name)}" data-t0-unix="{t0:.6f}" data-tracks="{esc(json.dumps([vt.name for vt in tracks]))}">
<style>
{VIEWER_CSS}</style>
<p>Tracks: {legend} &middot; t0 = {esc(when)} &middot; times are seconds since t0.</p>
{lane_line}
<div class="controls">
  <button id="play" type="button" title="play / pause">&#9654;</button>
  <label for="cursor">time cursor</label>
  <input id="cursor" type="range" min="0" max="{t_end:.3f}" step="{CURSOR_STEP_S}" value="0">
  <span id="cursor-time">0.00 s</span>
  <label><input id="follow" type="checkbox"> follow</label>
  <div id="readout"></div>
</div>
{panels}
<div class="note">Drawing: at most {max_points} points per trace; longer traces are decimated evenly (mode and lane traces keep every change).
<ul>{notes_html}</ul>GNSS trust = the estimator's decision at the first track step after each fix. Click a point of any panel to move the cursor there.</div>
{figs}
<script type="application/json" id="viewer-data">{data}</script>
<script>
{VIEWER_JS}
</script>
</section>
"""


def _static(name: str) -> str:
    """A file of the package data in rtkdr/viewer/static/ (pyproject package-data ships it in the wheel)."""
    return (resources.files("rtkdr.viewer") / "static" / name).read_text(encoding="utf-8")


# The page's script and style live in static/viewer.js and static/viewer.css (edited as JS and CSS,
# not inside a Python string); %CONFIG% in the script is the plotly config above.
VIEWER_JS = "\n" + _static("viewer.js").replace("%CONFIG%", json.dumps(PLOTLY_CONFIG))
VIEWER_CSS = _static("viewer.css")


def plotly_js_tag() -> str:
    """plotly.js inlined (the page must work offline: no CDN)."""
    from plotly.offline import get_plotlyjs

    return f'<script type="text/javascript">{get_plotlyjs()}</script>'


def page_html(title: str, body: str) -> str:
    """A complete standalone page: plotly.js inlined once, then ``body``."""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html_lib.escape(title)}</title>
{plotly_js_tag()}
</head><body style="margin: 12px 18px;">
{body}
</body></html>
"""


def view_page(drive: Drive, view: View) -> str:
    """The viewer as its own page."""
    esc = html_lib.escape
    head = f"<h2>rtkdr viewer: {esc(drive.name)}</h2><p class=\"note\">{esc(str(drive.config.get('description', '')))}</p>"
    return page_html(f"rtkdr viewer: {drive.name}", head + view.body_html)


def write_view(path: str | Path, drive: Drive, view: View) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(view_page(drive, view), encoding="utf-8")
    return path

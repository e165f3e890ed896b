"""The studio's plot data on the wire (issue 27.4-5): level of detail, float32 packing, and the colour scheme.

Level of detail: a trace is sent with at most ``LOD_POINTS`` points (evenly spread, or each bucket's min and max
of y for an error plot, so a spike survives; gaps kept); long numeric arrays travel as plotly's typed arrays
(``{dtype: f4, bdata: base64}``). Colours: one meaning each (:data:`COLOUR_KEY`, shown on the page).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rtkdr.viewer import html as vh

CURRENT, PREVIOUS = "current run", "previous run"
# level of detail (issue 27.4): the overview sends at most LOD_POINTS per trace (a plan ~1000 px wide shows no more);
# a zoom asks for the window at full resolution (plan_detail). Long numeric arrays travel as plotly's typed arrays
# (base64 float32: 4 bytes a value instead of ~9 characters of JSON)
LOD_POINTS = 3000
CURSOR_POINTS = LOD_POINTS  # the cursor's interpolation data per track (0.16 s apart on a 10-minute drive)
PACK_MIN = 256
MARKER_POINTS = 1500  # a markers-only trace in the overview: each marker is an SVG node (the draw's largest cost)


# one colour, one meaning (issue 27.5): green and red only say better / worse (the metrics); orange is the epoch
# debugger's overlay; the cursor line is pink. The key travels with the view (colour_key) and is shown on the page.
TRACK_COLOURS = {"reference": "#222222", "gnss": "#8c564b", CURRENT: "#1f77b4", PREVIOUS: "#9467bd"}
FIX_COLOURS = {"0 invalid": "#000000", "1 single": "#b0b0b0", "2 DGNSS": "#808080", "4 RTK fixed": "#17becf", "5 RTK float": "#bcbd22",
               "6 dead reckoning": "#c49c94"}
APPLIED, NOT_APPLIED = "#e6ab02", "#e7298a"
SEGMENT_COLOURS = {"tunnel": "rgba(90,90,90,0.35)", "outage": "rgba(150,150,150,0.30)", "multipath": "rgba(160,160,255,0.35)"}
COLOUR_KEY: tuple[tuple[str, str], ...] = (
    ("reference", TRACK_COLOURS["reference"]), ("GNSS only", TRACK_COLOURS["gnss"]), ("current run", TRACK_COLOURS[CURRENT]),
    ("previous / baseline run", TRACK_COLOURS[PREVIOUS]), ("GNSS trusted by 3.3 (open circle)", APPLIED), ("GNSS not trusted (x)", NOT_APPLIED),
    ("RTK fixed fix", FIX_COLOURS["4 RTK fixed"]), ("RTK float fix", FIX_COLOURS["5 RTK float"]), ("single fix", FIX_COLOURS["1 single"]),
    ("DGNSS fix", FIX_COLOURS["2 DGNSS"]), ("multipath segment", SEGMENT_COLOURS["multipath"]),
    ("epoch debugger", "#ff7f0e"), ("time cursor", "#e377c2"), ("metrics: better", "#2ca02c"), ("metrics: worse", "#d62728"),
)


def _track_colour(name: str) -> str | None:
    if name == "reference":
        return TRACK_COLOURS["reference"]
    if name.startswith("GNSS only"):
        return TRACK_COLOURS["gnss"]
    return TRACK_COLOURS.get(name)


def recolour(fig: dict[str, Any]) -> dict[str, Any]:
    """The studio's colour scheme over a viewer figure (plan or lateral), by trace name; in place, returned."""
    for tr in fig.get("data", []):
        name = str(tr.get("name") or "")
        base = name.removeprefix("cursor:")
        colour = _track_colour(base)
        if name.startswith("GNSS fix "):
            colour = FIX_COLOURS.get(name.removeprefix("GNSS fix "), "#7f7f7f")
        elif name.startswith("GNSS trusted"):
            colour = APPLIED
        elif name.startswith("GNSS not trusted"):
            colour = NOT_APPLIED
        elif name.startswith("segment: "):
            colour = SEGMENT_COLOURS.get(name.removeprefix("segment: "))
        if colour is None:
            continue
        for part in ("line", "marker"):
            if isinstance(tr.get(part), dict) and "color" in tr[part]:
                tr[part]["color"] = colour
            if part == "marker" and isinstance(tr.get("marker"), dict) and isinstance(tr["marker"].get("line"), dict) and name.startswith("GNSS"):
                tr["marker"]["line"]["color"] = colour
    for sh in fig.get("layout", {}).get("shapes", []) or []:
        if "240,140,40" in str(sh.get("fillcolor", "")):
            sh["fillcolor"] = "rgba(160,160,255,0.18)"
    return fig


def pack(values) -> Any:
    """A 1-D numeric sequence (None / nan: a gap) as plotly's typed array {dtype: f4, bdata: base64}; short ones as they are."""
    import base64

    if not isinstance(values, (list, tuple, np.ndarray)) or len(values) < PACK_MIN:
        return values
    try:
        a = np.asarray([math.nan if v is None else v for v in values], dtype=np.float32)
    except (TypeError, ValueError):  # strings, pairs: left as JSON
        return values
    if a.ndim != 1:
        return values
    return {"dtype": "f4", "bdata": base64.b64encode(a.tobytes()).decode("ascii")}


def _per_point_keys(tr: dict[str, Any], n: int) -> list[str]:
    return [k for k in ("x", "y", "customdata", "text", "hovertext") if isinstance(tr.get(k), (list, tuple, np.ndarray)) and len(tr[k]) == n]


def _minmax_index(y: np.ndarray, n_max: int) -> np.ndarray:
    """Indices of each bucket's smallest and largest y (a spike survives decimation), first and last kept."""
    n = len(y)
    b = max(1, math.ceil(2 * n / n_max))
    m = (n + b - 1) // b * b
    yy = np.full(m, np.nan)
    yy[:n] = y
    rows = yy.reshape(-1, b)
    finite = np.isfinite(rows)
    lo = np.where(finite, rows, np.inf).argmin(axis=1)
    hi = np.where(finite, rows, -np.inf).argmax(axis=1)
    base = np.arange(len(rows)) * b
    idx = np.concatenate([base + lo, base + hi, [0, n - 1]])
    idx = idx[idx < n]
    gaps = np.flatnonzero(~np.isfinite(y))  # gaps stay gaps
    return np.unique(np.concatenate([idx, gaps]))


def decimate_trace(tr: dict[str, Any], n_max: int = LOD_POINTS, minmax: bool = False) -> dict[str, Any]:
    """The trace with at most ~n_max points: evenly spread (plan), or each bucket's min and max of y (minmax: error
    plots along a monotonic x); gaps (None) kept. Per-point arrays (customdata, text) follow the same indices."""
    x = tr.get("x")
    if not isinstance(x, (list, tuple)) or len(x) <= n_max:
        return tr
    n = len(x)
    xs = np.asarray([math.nan if v is None else v for v in x], dtype=float)
    ys = np.asarray([math.nan if v is None else v for v in tr.get("y", x)], dtype=float) if isinstance(tr.get("y"), (list, tuple)) else xs
    if minmax:
        idx = _minmax_index(ys, n_max)
    else:
        ok = np.flatnonzero(np.isfinite(xs) & np.isfinite(ys))
        idx = np.unique(np.concatenate([ok[vh.decimation_index(len(ok), n_max)], np.flatnonzero(~(np.isfinite(xs) & np.isfinite(ys)))]))
    out = dict(tr)
    for k in _per_point_keys(tr, n):
        v = tr[k]
        out[k] = [v[i] for i in idx.tolist()]
    return out


def lod_figure(fig: dict[str, Any], n_max: int = LOD_POINTS, minmax: bool = False) -> dict[str, Any]:
    """A plotly figure dict decimated trace by trace and packed for the transfer."""
    data = []
    for tr in fig.get("data", []):
        markers = str(tr.get("mode", "lines")) == "markers"
        t = decimate_trace(tr, min(n_max, MARKER_POINTS) if markers else n_max, minmax and str(tr.get("mode", "lines")) == "lines")
        data.append({k: (pack(v) if k in ("x", "y", "customdata") else v) for k, v in t.items()})
    return {**fig, "data": data}

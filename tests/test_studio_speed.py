"""The studio's view on the way to long drives (issue 27.4): built from parts kept between views, at a level of detail,
and still the viewer's own figure (known answer: the plan as rtkdr.viewer builds it whole). Timing is benchmarks/studio_speed.py's."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("plotly", reason="the studio needs plotly: pip install 'rtkdr[studio]'")

from rtkdr.data import COMMA2K19_DRIVE  # noqa: E402
from rtkdr.studio import figures as F  # noqa: E402
from rtkdr.studio.state import Studio  # noqa: E402
from rtkdr.viewer import html as vh  # noqa: E402


def test_assembled_plan_is_the_viewers_and_zoom_gives_full_resolution():
    st = Studio([COMMA2K19_DRIVE])
    s = st.slots[0]
    st.run_now(s, {})
    F.view_payload(s.drive, s.current, s.previous)  # the first run's parts are kept ...
    st.run_now(s, {"fusion.method": "paper"})  # ... and reused, renamed, when it becomes the previous run
    view = F.view_payload(s.drive, s.current, s.previous)
    tracks = F.studio_tracks(s.drive, s.current, s.previous)
    plane = vh.view_plane(s.drive)
    grid = {vt.name: plane.to_grid(vt.track.lat_deg, vt.track.lon_deg) for vt in tracks}
    whole = json.loads(vh._plan_figure(s.drive, tracks, grid, plane, None, None, vh._colours(tracks), F.LOD_POINTS,
                                       view["t0_unix_s"]).to_json(validate=False))
    whole = F.lod_figure(F.recolour(whole))
    mine = view["figures"]["plan"]["data"]
    assert [t["name"] for t in mine] == [t["name"] for t in whole["data"]]
    for a, b in zip(mine, whole["data"]):
        for k in ("x", "y", "customdata", "line", "marker", "hovertemplate"):
            assert json.dumps(a.get(k)) == json.dumps(b.get(k)), (a["name"], k)
    # the previous run's line is the first run's, under its new name and colour
    prev = next(t for t in mine if t["name"] == F.PREVIOUS)
    assert prev["line"]["color"] == F.TRACK_COLOURS[F.PREVIOUS] and prev["hovertemplate"].startswith(F.PREVIOUS + "<br>")
    # a zoom: the window at full resolution, more samples of the current run than the overview holds there
    cur_i = next(i for i, t in enumerate(mine) if t["name"] == F.CURRENT)
    e, n = grid[F.CURRENT]
    k = len(e) // 2
    win = ((e[k] - 30, e[k] + 30), (n[k] - 30, n[k] + 30))
    detail = F.plan_detail(s.drive, s.current, s.previous, *win)
    n_full = int(((e > win[0][0]) & (e < win[0][1]) & (n > win[1][0]) & (n < win[1][1])).sum())
    got = detail["traces"][str(cur_i)]["x"]
    assert n_full > 20 and len(got["bdata"]) * 3 // 4 // 4 >= n_full  # float32, base64: every sample in the window


def test_assembled_lateral_is_the_viewers():
    """The lateral-error figure from its kept parts: the traces as rtkdr.viewer builds them whole (before the level of detail)."""
    st = Studio([COMMA2K19_DRIVE])
    s = st.slots[0]
    st.run_now(s, {})
    st.run_now(s, {"fusion.method": "paper"})
    tracks = F.studio_tracks(s.drive, s.current, s.previous)
    plane = vh.view_plane(s.drive)
    colours = vh._colours(tracks)
    t0 = min(float(t.track.t_s.min()) for t in tracks)
    mine = F._lateral(s.drive, tracks, plane, colours, 10**9, t0, s.current, s.previous)
    whole = json.loads(vh._lateral_figure(s.drive, tracks, plane, colours, 10**9, t0).to_json(validate=False))
    assert len(mine["data"]) == len(whole["data"]) == 3
    for a, b in zip(mine["data"], whole["data"]):
        for k in ("name", "mode", "x", "y", "customdata", "line", "marker", "hovertemplate"):
            assert json.dumps(a.get(k)) == json.dumps(b.get(k)), (a["name"], k)
    assert json.dumps(mine["layout"].get("shapes")) == json.dumps(whole["layout"].get("shapes"))

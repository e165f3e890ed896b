"""The viewer page and the report, without a browser: structure, offline-ness, lanes, decimation."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest

from rtkdr.data import COMMA2K19_DRIVE
from rtkdr.eval import evaluation_plane
from rtkdr.faults import mid_gnss_outage
from rtkdr.io.drive import load_drive
from rtkdr.replay import run_drive
from rtkdr.viewer.html import build_view, change_index, decimation_index, view_page
from rtkdr.viewer.lanes import Lane, LaneMap
from rtkdr.viewer.matching import PlaneLanes
from rtkdr.viewer.report import report_html
from rtkdr.viewer.tracks import ViewTrack, default_tracks, run_track

EXTERNAL_SRC = re.compile(r"<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=\s*[\"']?\s*(?:https?:)?//", re.I)
LANE_WIDTH_M = 3.7


@pytest.fixture(scope="module")
def drive():
    return load_drive(COMMA2K19_DRIVE)


@pytest.fixture(scope="module")
def runs(drive):
    return run_drive(drive), run_drive(mid_gnss_outage(drive, 30.0))


def lanes_along_reference(drive) -> LaneMap:
    """A 3-lane road whose lane 1 centreline is the reference path (test geometry, not a survey)."""
    plane = evaluation_plane(drive)
    e, n = plane.to_grid(drive.reference.lat_deg, drive.reference.lon_deg)
    keep = np.concatenate([[True], np.hypot(np.diff(e), np.diff(n)) > 0.05])
    e, n = e[keep], n[keep]
    yaw = np.unwrap(np.arctan2(np.gradient(n), np.gradient(e)))
    lanes = []
    for idx in range(3):
        left = (idx - 1) * LANE_WIDTH_M
        lat, lon = plane.to_geodetic(e - np.sin(yaw) * left, n + np.cos(yaw) * left)
        lanes.append(Lane(f"i280/{idx}", "i280", idx, LANE_WIDTH_M, lat, lon))
    return LaneMap(tuple(lanes), (), "test")


def figures(html: str) -> dict:
    return {m.group(1): json.loads(m.group(2).replace("<\\/", "</"))
            for m in re.finditer(r'<script type="application/json" id="fig-(\w+)">(.*?)</script>', html, re.S)}


def test_page_structure_and_offline(drive, runs):
    fused, outage = runs
    tracks = default_tracks(drive, [run_track(fused.track), run_track(outage.track, "outage run", "other")])
    view = build_view(drive, tracks)
    html = view_page(drive, view)
    for needle in ('<div id="plan"', '<div id="lateral"', '<div id="internals"', '<input id="cursor"', 'id="readout"'):
        assert needle in html
    assert not EXTERNAL_SRC.search(html), EXTERNAL_SRC.search(html)
    assert "Plotly.newPlot" in html and len(html) > 3_000_000  # plotly.js is inlined
    figs = figures(html)
    names = [t.get("name") for t in figs["plan"]["data"]]
    for name in ("reference", "GNSS only (single point)", "GNSS+DR", "outage run"):
        assert name in names and f"cursor:{name}" in names
    assert any(n and n.startswith("GNSS fix 1") for n in names)
    assert "GNSS trusted (GNSS+DR)" in names and "GNSS not trusted (GNSS+DR)" in names
    assert figs["plan"]["layout"]["yaxis"]["scaleanchor"] == "x"
    assert [t["name"] for t in figs["lateral"]["data"]] == ["GNSS only (single point)", "GNSS+DR", "outage run"]
    internal_names = {t["name"] for t in figs["internals"]["data"]}
    assert {"GNSS+DR: mode", "GNSS+DR: slope [deg]", "GNSS+DR: DR error estimate h_std [m]", "outage run: mode"} <= internal_names
    assert view.trace_counts == {k: len(v["data"]) for k, v in figs.items()}


def test_tracks_without_diagnostics_draw_no_internals_and_no_trust(drive, runs):
    fused = runs[0].track
    bare = ViewTrack("positions only", fused, "fused")  # e.g. a CSV with just t_s, lat_deg, lon_deg
    figs = figures(view_page(drive, build_view(drive, default_tracks(drive, [bare]))))
    assert not any("trusted" in (t.get("name") or "") for t in figs["plan"]["data"])
    assert figs["internals"]["data"] == []
    assert "no track with the estimator's diagnostics" in json.dumps(figs["internals"]["layout"])


def test_decimation_is_said_and_bounded(drive, runs):
    view = build_view(drive, default_tracks(drive, [run_track(runs[0].track)]), max_points=500)
    assert any("GNSS+DR: 4974 samples drawn as 500" in n for n in view.notes)
    html = view.body_html
    assert "at most 500 points per trace" in html and "GNSS+DR: 4974 samples drawn as 500" in html
    for fig in figures(html).values():
        for tr in fig["data"]:
            assert len(tr.get("x") or []) <= 502  # + the nan gaps between runs


def test_lane_panel_and_match(drive, runs):
    lanes = lanes_along_reference(drive)
    view = build_view(drive, default_tracks(drive, [run_track(runs[0].track)]), lanes)
    assert "lanes" in view.trace_counts and '<div id="lanes"' in view.body_html and 'id="lane-match"' in view.body_html
    rates = {m.track_name: m for m in view.lane_matches}
    assert set(rates) == {"GNSS only (single point)", "GNSS+DR"}
    # the drive's lateral errors are ~0.3-0.5 m, well inside a 3.7 m lane
    assert rates["GNSS+DR"].rate > 0.97 and set(rates["GNSS+DR"].reference_lane) == {"i280/1"}
    names = [t["name"] for t in figures(view.body_html)["plan"]["data"]]
    assert "lanes" in names and "lane ids" in names


def test_too_many_tracks(drive, runs):
    t = runs[0].track
    tracks = default_tracks(drive, [run_track(t, "a"), run_track(t, "b", "other"), run_track(t, "c", "other")])
    with pytest.raises(ValueError, match="at most 4 tracks"):
        build_view(drive, tracks)


def test_report_page(drive, runs):
    lanes = lanes_along_reference(drive)
    page, view = report_html(drive, lane_map=lanes, run=runs[0])
    for needle in ('id="metrics"', 'id="segment-metrics"', 'id="read-reports"', 'id="engine-rejections"', 'id="lane-match-rate"',
                   '<div id="plan"', 'src="data:image/png;base64,'):
        assert needle in page, needle
    assert "<iframe" not in page and not EXTERNAL_SRC.search(page)
    assert page.count("<h2>Viewer</h2>") == 1 and "GNSS only (single point)" in page and "lateral RMS [m]" in page


def test_helpers():
    assert list(decimation_index(5, 10)) == [0, 1, 2, 3, 4]
    idx = decimation_index(100_001, 20_000)
    assert len(idx) == 20_000 and idx[0] == 0 and idx[-1] == 100_000
    modes = np.array(["init", "init", "dr", "dr", "dr", "gnss"], dtype=object)
    assert list(change_index(modes)) == [0, 1, 2, 4, 5]


def test_simulated_drive_lanes_agree_with_its_truth(tmp_path):
    sim = pytest.importorskip("rtkdr.sim", reason="the simulator is not in this checkout")
    folder = tmp_path / "tunnel-1km"
    sim.write_drive(sim.simulate("tunnel-1km", seed=1), folder)
    from rtkdr.viewer.lanes import load_lane_map

    drive = load_drive(folder)
    plane = evaluation_plane(drive)
    lanes = PlaneLanes.of(load_lane_map(folder / "lanes.geojson"), plane)
    e, n = plane.to_grid(drive.reference.lat_deg, drive.reference.lon_deg)
    mine = lanes.lane_ids_at(e, n)
    with (folder / "reference.csv").open() as f:
        truth = [row["lane_id"] for row in csv.DictReader(line for line in f if not line.startswith("#"))]
    truth = np.array(truth, dtype=object)
    assert len(truth) == len(mine)
    has = truth != ""
    # the simulator drives the car on its lane's centreline: polygon matching must find that lane
    assert has.mean() > 0.5 and np.mean(mine[has] == truth[has]) > 0.999

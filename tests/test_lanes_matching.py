"""Lane map format and lane matching on a synthetic straight 3-lane road."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rtkdr.io.drive import Reference
from rtkdr.io.projection import Plane
from rtkdr.io.track import Track
from rtkdr.viewer.lanes import Boundary, Lane, LaneMap, LaneMapError, lane_map_geojson, load_lane_map, write_lane_map
from rtkdr.viewer.matching import PlaneLanes, lane_sequence, match_lanes

LAT0, LON0 = 37.4, 127.1  # Pangyo, where the paper drove
WIDTH_M = 3.5
ROAD_M = 400.0
SPEED_MPS = 20.0


def plane() -> Plane:
    return Plane.for_drive("tm", np.array([LAT0]), np.array([LON0]))


def three_lane_map(p: Plane) -> LaneMap:
    """Road 'r1' due grid east; lane 0 (rightmost, driving east = southmost) at north -3.5 m."""
    e = np.linspace(-20.0, ROAD_M + 20.0, 50)
    lanes = []
    for idx in range(3):
        lat, lon = p.to_geodetic(e, np.full_like(e, (idx - 1) * WIDTH_M))
        lanes.append(Lane(f"r1/{idx}", "r1", idx, WIDTH_M, lat, lon))
    bounds = []
    for k in range(4):
        lat, lon = p.to_geodetic(e, np.full_like(e, (k - 1.5) * WIDTH_M))
        bounds.append(Boundary("solid" if k in (0, 3) else "dashed", lat, lon))
    return LaneMap(tuple(lanes), tuple(bounds), "synthetic")


def reference(p: Plane) -> Reference:
    t = np.arange(0.0, ROAD_M / SPEED_MPS, 0.05)
    lat, lon = p.to_geodetic(t * SPEED_MPS, np.zeros_like(t))
    n = len(t)
    return Reference(t, lat, lon, np.zeros(n), np.full(n, math.nan), np.full(n, SPEED_MPS))


def track(p: Plane, north_m) -> Track:
    t = np.arange(0.0, ROAD_M / SPEED_MPS, 0.01)  # 100 Hz, like a wheel-speed step
    north = north_m(t) if callable(north_m) else np.full_like(t, north_m)
    lat, lon = p.to_geodetic(t * SPEED_MPS, north)
    return Track.minimal(t, lat, lon)


@pytest.fixture(scope="module")
def road():
    p = plane()
    m = three_lane_map(p)
    return p, m, PlaneLanes.of(m, p), reference(p)


def test_reference_is_in_lane_1(road):
    p, m, lanes, ref = road
    fused = track(p, 0.0)
    match = match_lanes(fused, ref, lanes, p)
    assert set(match.reference_lane) == {"r1/1"}
    assert match.n_reference_in_lane == len(ref.t_s)


@pytest.mark.parametrize("offset_m, rate", [(0.4, 1.0), (-0.4, 1.0), (3.5, 0.0), (-3.5, 0.0)])
def test_offset_track_rate(road, offset_m, rate):
    p, m, lanes, ref = road
    match = match_lanes(track(p, offset_m), ref, lanes, p)
    assert match.rate == pytest.approx(rate)
    expected = "r1/1" if rate == 1.0 else ("r1/2" if offset_m > 0 else "r1/0")
    assert set(match.track_lane) == {expected}


def test_crossing_midway_is_half(road):
    p, m, lanes, ref = road
    duration = ROAD_M / SPEED_MPS
    # a slow lane change from the centre of lane 1 to the centre of lane 2: the boundary is crossed at half time
    match = match_lanes(track(p, lambda t: WIDTH_M * t / duration), ref, lanes, p)
    assert match.rate == pytest.approx(0.5, abs=0.02)
    runs = lane_sequence(match.t_s, match.track_lane)
    assert [r[2] for r in runs] == ["r1/1", "r1/2"]
    assert runs[0][1] == pytest.approx(duration / 2, abs=0.2)


def test_no_position_counts_as_mismatch_and_outside_is_empty(road):
    p, m, lanes, ref = road
    t = np.array([0.0, 1.0])
    empty = Track.minimal(t, np.full(2, math.nan), np.full(2, math.nan))
    match = match_lanes(empty, ref, lanes, p)
    assert match.rate == 0.0 and set(match.track_lane) == {""}
    ids = lanes.lane_ids_at(np.array([100.0, 100.0, 100.0]), np.array([20.0, 5.0, math.nan]))
    assert list(ids) == ["", "r1/2", ""]


def test_overlap_goes_to_nearest_centreline():
    p = plane()
    e = np.linspace(0.0, 100.0, 20)
    lanes = []
    for idx, north in enumerate((0.0, 2.0)):  # overlapping 3.5 m lanes 2 m apart
        lat, lon = p.to_geodetic(e, np.full_like(e, north))
        lanes.append(Lane(f"a/{idx}", "a", idx, WIDTH_M, lat, lon))
    pl = PlaneLanes.of(LaneMap(tuple(lanes)), p)
    assert list(pl.lane_ids_at(np.array([50.0, 50.0]), np.array([0.9, 1.1]))) == ["a/0", "a/1"]


def test_flat_caps(road):
    p, m, lanes, ref = road
    # the centrelines end at east = -20 m: a round cap would reach -21.75 m
    assert list(lanes.lane_ids_at(np.array([-19.0, -20.5]), np.array([0.0, 0.0]))) == ["r1/1", ""]


def test_round_trip(tmp_path, road):
    p, m, lanes, ref = road
    path = tmp_path / "lanes.geojson"
    write_lane_map(m, path)
    doc = json.loads(path.read_text())
    assert doc["properties"] == {"format": "rtkdr-lanes", "version": 1}
    back = load_lane_map(path)
    assert [l.lane_id for l in back.lanes] == ["r1/0", "r1/1", "r1/2"]
    assert [b.style for b in back.boundaries] == ["solid", "dashed", "dashed", "solid"]
    np.testing.assert_allclose(back.lanes[1].lat_deg, m.lanes[1].lat_deg, atol=1e-9)


def _doc_with(feature_props: dict, geometry=None) -> dict:
    good = lane_map_geojson(three_lane_map(plane()))
    f = good["features"][1]
    f["properties"].update(feature_props)
    if geometry is not None:
        f["geometry"] = geometry
    return good


@pytest.mark.parametrize(
    "doc_fn, needle",
    [
        (lambda: {"type": "FeatureCollection", "features": []}, "format"),
        (lambda: {**lane_map_geojson(three_lane_map(plane())), "properties": {"format": "rtkdr-lanes", "version": 2}}, "version 2"),
        (lambda: _doc_with({"index": -1}), "feature 1: index"),
        (lambda: _doc_with({"lane_id": "r1/7"}), "feature 1: lane_id"),
        (lambda: _doc_with({"width_m": 0}), "feature 1: width_m"),
        (lambda: _doc_with({"kind": "kerb"}), "feature 1: properties.kind"),
        (lambda: _doc_with({}, {"type": "Point", "coordinates": [0, 0]}), "feature 1: geometry must be a LineString"),
        (lambda: _doc_with({}, {"type": "LineString", "coordinates": [[0, 0]]}), "feature 1: a LineString needs"),
        (lambda: _doc_with({}, {"type": "LineString", "coordinates": [[37.4, 127.1], [37.4, 127.2]]}), "feature 1: coordinates out of range"),
        (lambda: _doc_with({"lane_id": "r1/0", "index": 0}), "feature 1: lane_id 'r1/0' already used by feature 0"),
    ],
)
def test_loader_errors_name_file_and_feature(tmp_path, doc_fn, needle):
    path = tmp_path / "bad.geojson"
    path.write_text(json.dumps(doc_fn()))
    with pytest.raises(LaneMapError) as exc:
        load_lane_map(path)
    assert str(path) in str(exc.value) and needle in str(exc.value)


def test_loader_bad_json(tmp_path):
    path = tmp_path / "lanes.geojson"
    path.write_text('{"type": "FeatureCollection",\n "features": [}')
    with pytest.raises(LaneMapError, match="line 2"):
        load_lane_map(path)

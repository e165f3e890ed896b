"""Lanelet2 OSM and OpenDRIVE importers on small hand-written files."""

from __future__ import annotations

import numpy as np
import pytest

from rtkdr.io.projection import Plane
from rtkdr.viewer.importers import import_lane_map, import_lanelet2_osm, import_opendrive
from rtkdr.viewer.lanes import LaneMapError, load_lane_map, write_lane_map
from rtkdr.viewer.matching import PlaneLanes

LAT0, LON0 = 37.4, 127.1


def plane() -> Plane:
    return Plane.for_drive("tm", np.array([LAT0]), np.array([LON0]))


def _node(p: Plane, nid: int, east: float, north: float) -> str:
    lat, lon = p.to_geodetic(east, north)
    return f'  <node id="{nid}" lat="{float(lat):.10f}" lon="{float(lon):.10f}"/>'


def lanelet2_file(tmp_path):
    """Two eastbound lanes (3.5 m and 3.0 m) between three painted lines, plus a crosswalk to skip.

    Line 10 (north -3.5, solid), 11 (north 0, dashed), 12 (north 3.0, solid; drawn westward:
    lanelet 101 uses it as an inverted left bound, which Lanelet2 allows).
    """
    p = plane()
    nodes = [_node(p, 1, 0, -3.5), _node(p, 2, 50, -3.5), _node(p, 3, 100, -3.5),
             _node(p, 4, 0, 0.0), _node(p, 5, 100, 0.0),
             _node(p, 6, 100, 3.0), _node(p, 7, 0, 3.0),
             _node(p, 8, 60, -3.5), _node(p, 9, 60, 3.0)]
    xml = "\n".join([
        "<?xml version='1.0' encoding='UTF-8'?>",
        "<osm version='0.6' generator='hand'>",
        *nodes,
        '  <way id="10"><nd ref="1"/><nd ref="2"/><nd ref="3"/><tag k="type" v="line_thin"/><tag k="subtype" v="solid"/></way>',
        '  <way id="11"><nd ref="4"/><nd ref="5"/><tag k="type" v="line_thin"/><tag k="subtype" v="dashed"/></way>',
        '  <way id="12"><nd ref="6"/><nd ref="7"/><tag k="type" v="line_thin"/><tag k="subtype" v="solid"/></way>',
        '  <way id="13"><nd ref="8"/><nd ref="9"/><tag k="type" v="virtual"/></way>',
        '  <relation id="100"><member type="way" role="left" ref="11"/><member type="way" role="right" ref="10"/>'
        '<tag k="type" v="lanelet"/><tag k="subtype" v="road"/></relation>',
        '  <relation id="101"><member type="way" role="left" ref="12"/><member type="way" role="right" ref="11"/>'
        '<tag k="type" v="lanelet"/><tag k="subtype" v="road"/></relation>',
        '  <relation id="102"><member type="way" role="left" ref="13"/><member type="way" role="right" ref="13"/>'
        '<tag k="type" v="lanelet"/><tag k="subtype" v="crosswalk"/></relation>',
        "</osm>",
    ])
    path = tmp_path / "map.osm"
    path.write_text(xml)
    return path


def test_lanelet2(tmp_path):
    m = import_lanelet2_osm(lanelet2_file(tmp_path))
    assert [(l.lane_id, l.road_id, l.index) for l in m.lanes] == [("ll100/0", "ll100", 0), ("ll100/1", "ll100", 1)]
    assert [round(l.width_m, 3) for l in m.lanes] == [3.5, 3.0]
    p = plane()
    e, n = p.to_grid(m.lanes[1].lat_deg, m.lanes[1].lon_deg)
    np.testing.assert_allclose(n, 1.5, atol=1e-3)
    assert e[0] < e[-1]  # centreline in the driving direction (east), though its left bound runs west
    assert sorted(b.style for b in m.boundaries) == ["dashed", "solid", "solid"]  # the virtual line is not drawn
    pl = PlaneLanes.of(m, p)
    assert list(pl.lane_ids_at(np.array([50.0, 50.0, 50.0]), np.array([-1.0, 2.0, 4.0]))) == ["ll100/0", "ll100/1", ""]
    # through the rtkdr-lanes file and back
    write_lane_map(m, tmp_path / "lanes.geojson")
    assert [l.lane_id for l in load_lane_map(tmp_path / "lanes.geojson").lanes] == ["ll100/0", "ll100/1"]
    assert [l.lane_id for l in import_lane_map(tmp_path / "map.osm").lanes] == ["ll100/0", "ll100/1"]


def test_lanelet2_errors(tmp_path):
    bad = tmp_path / "bad.osm"
    bad.write_text('<osm><node id="1" lat="37.4" lon="127.1"/><relation id="5"><member type="way" role="left" ref="9"/>'
                   '<tag k="type" v="lanelet"/></relation></osm>')
    with pytest.raises(LaneMapError, match=r"bad.osm: lanelet 5: needs a 'left' and a 'right' way member"):
        import_lanelet2_osm(bad)
    bad.write_text("<osm><node id='1' lat='37.4' lon='127.1'/>")
    with pytest.raises(LaneMapError, match="not a readable OSM XML"):
        import_lanelet2_osm(bad)


XODR = """<?xml version="1.0" standalone="yes"?>
<OpenDRIVE>
  <header revMajor="1" revMinor="6" name="straight" version="1.00">
    <geoReference><![CDATA[+proj=tmerc +lat_0=37.4 +lon_0=127.1 +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs]]></geoReference>
  </header>
  <road name="straight" length="100.0" id="1" junction="-1" rule="RHT">
    <link/>
    <planView>
      <geometry s="0.0" x="0.0" y="0.0" hdg="0.0" length="100.0"><line/></geometry>
    </planView>
    <elevationProfile><elevation s="0.0" a="0.0" b="0.0" c="0.0" d="0.0"/></elevationProfile>
    <lanes>
      <laneSection s="0.0">
        <left>
          <lane id="1" type="driving" level="false"><width sOffset="0.0" a="3.5" b="0.0" c="0.0" d="0.0"/></lane>
        </left>
        <center><lane id="0" type="driving" level="false"/></center>
        <right>
          <lane id="-1" type="driving" level="false"><width sOffset="0.0" a="3.5" b="0.0" c="0.0" d="0.0"/></lane>
          <lane id="-2" type="driving" level="false"><width sOffset="0.0" a="3.0" b="0.0" c="0.0" d="0.0"/></lane>
          <lane id="-3" type="sidewalk" level="false"><width sOffset="0.0" a="2.0" b="0.0" c="0.0" d="0.0"/></lane>
        </right>
      </laneSection>
    </lanes>
  </road>
</OpenDRIVE>
"""


def test_opendrive(tmp_path):
    pytest.importorskip("pyxodr", reason="OpenDRIVE import needs the optional pyxodr package")
    path = tmp_path / "straight.xodr"
    path.write_text(XODR)
    m = import_opendrive(path)
    got = {l.lane_id: l for l in m.lanes}
    assert sorted(got) == ["1.0L/0", "1.0R/0", "1.0R/1"]  # the sidewalk is not a driving lane
    p = plane()
    for lane_id, north, width, eastward in (("1.0R/0", -5.0, 3.0, True), ("1.0R/1", -1.75, 3.5, True), ("1.0L/0", 1.75, 3.5, False)):
        lane = got[lane_id]
        e, n = p.to_grid(lane.lat_deg, lane.lon_deg)
        np.testing.assert_allclose(n, north, atol=0.01)
        assert lane.width_m == pytest.approx(width, abs=0.01)
        assert (e[-1] > e[0]) == eastward  # left lanes drive against the reference line under RHT
        assert abs(e[-1] - e[0]) == pytest.approx(100.0, abs=0.6)


def test_opendrive_needs_a_georeference(tmp_path):
    pytest.importorskip("pyxodr", reason="OpenDRIVE import needs the optional pyxodr package")
    path = tmp_path / "local.xodr"
    path.write_text(XODR.replace("<geoReference>", "<!--").replace("</geoReference>", "-->"))
    with pytest.raises(LaneMapError, match="no header geoReference"):
        import_opendrive(path)
    m = import_opendrive(path, origin_lat_deg=LAT0, origin_lon_deg=LON0)
    e, n = plane().to_grid(m.lane("1.0R/1").lat_deg, m.lane("1.0R/1").lon_deg)
    np.testing.assert_allclose(n, -1.75, atol=0.01)


def test_import_lane_map_unknown_suffix(tmp_path):
    path = tmp_path / "map.shp"
    path.write_text("x")
    with pytest.raises(LaneMapError, match="unknown lane map type"):
        import_lane_map(path)

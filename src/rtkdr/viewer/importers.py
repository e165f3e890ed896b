"""Optional importers into the ``rtkdr-lanes`` lane map: Lanelet2 OSM XML and OpenDRIVE.

Lanelet2 (``.osm``): parsed with the standard library. Nodes carry ``lat``/``lon``;
a ``relation`` tagged ``type=lanelet`` has a ``left`` and a ``right`` member
way. Both bounds are resampled at the same relative arc lengths; the
centreline is their midpoints (in the right bound's direction, the driving
direction) and the width the mean distance between them. Lanelets side by
side in the same direction (one's left bound is the other's right bound)
form a road; ``index`` counts lanes from the rightmost.

OpenDRIVE (``.xodr``): read with ``pyxodr`` (optional dependency). Lanes of
type ``driving`` are imported, per road, lane section and side of the
reference line, so ``road_id`` is ``<road>.<section><R|L>``. Local x/y go to
WGS84 through the header's ``geoReference`` (a PROJ string), or, if the file
has none, through a transverse Mercator at a given origin.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from rtkdr.io.projection import Plane
from rtkdr.viewer.lanes import Boundary, Lane, LaneMap, LaneMapError

RESAMPLE_STEP_M = 1.0  # centreline spacing of imported Lanelet2 lanes
XODR_RESOLUTION_M = 0.5  # pyxodr sampling step along the reference line
PEDESTRIAN_SUBTYPES = ("crosswalk", "walkway", "stairs", "exit")
XODR_LANE_TYPES = ("driving",)


# --- Lanelet2 -----------------------------------------------------------------------------------

def _resample(xy: np.ndarray, n: int) -> np.ndarray:
    """Polyline (m, 2) -> n points at equal relative arc length."""
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    u = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(u, s, xy[:, 0]), np.interp(u, s, xy[:, 1])])


def _length(xy: np.ndarray) -> float:
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def import_lanelet2_osm(path: str | Path) -> LaneMap:
    """Lanelet2 OSM XML -> lane map (lanes + painted boundaries). Pedestrian lanelets are skipped."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise LaneMapError(path, f"not a readable OSM XML file: {exc}") from None
    nodes: dict[str, tuple[float, float]] = {}
    for nd in root.iter("node"):
        try:
            nodes[nd.attrib["id"]] = (float(nd.attrib["lat"]), float(nd.attrib["lon"]))
        except (KeyError, ValueError):
            raise LaneMapError(path, f"node {nd.attrib.get('id', '?')}: needs numeric lat and lon attributes "
                                     "(Lanelet2 files with local_x/local_y only are not supported)") from None
    ways: dict[str, tuple[list[str], dict[str, str]]] = {}
    for w in root.iter("way"):
        ways[w.attrib["id"]] = ([nd.attrib["ref"] for nd in w.iter("nd")], {t.attrib["k"]: t.attrib["v"] for t in w.iter("tag")})
    if not nodes:
        raise LaneMapError(path, "no nodes: not a Lanelet2 OSM file")
    lat_all = np.array([v[0] for v in nodes.values()])
    lon_all = np.array([v[1] for v in nodes.values()])
    plane = Plane.for_drive("tm", lat_all, lon_all)

    def way_xy(rel_id: str, way_id: str, role: str) -> np.ndarray:
        if way_id not in ways:
            raise LaneMapError(path, f"lanelet {rel_id}: {role} way {way_id} is not in the file")
        refs = ways[way_id][0]
        missing = [r for r in refs if r not in nodes]
        if missing or len(refs) < 2:
            raise LaneMapError(path, f"lanelet {rel_id}: {role} way {way_id} needs >= 2 nodes in the file (missing: {', '.join(missing) or 'none'})")
        lat = np.array([nodes[r][0] for r in refs])
        lon = np.array([nodes[r][1] for r in refs])
        return np.column_stack(plane.to_grid(lat, lon))

    lanelets: dict[str, dict] = {}
    for rel in root.iter("relation"):
        tags = {t.attrib["k"]: t.attrib["v"] for t in rel.iter("tag")}
        if tags.get("type") != "lanelet" or tags.get("subtype") in PEDESTRIAN_SUBTYPES:
            continue
        rid = rel.attrib["id"]
        members = {m.attrib.get("role"): m.attrib.get("ref") for m in rel.iter("member") if m.attrib.get("type") == "way"}
        if "left" not in members or "right" not in members:
            raise LaneMapError(path, f"lanelet {rid}: needs a 'left' and a 'right' way member")
        left, right = way_xy(rid, members["left"], "left"), way_xy(rid, members["right"], "right")
        # the bounds must run the same way; Lanelet2 itself tolerates an inverted shared bound
        if np.hypot(*(left[0] - right[-1])) + np.hypot(*(left[-1] - right[0])) < np.hypot(*(left[0] - right[0])) + np.hypot(*(left[-1] - right[-1])):
            left = left[::-1]
        n = max(2, int(math.ceil(max(_length(left), _length(right)) / RESAMPLE_STEP_M)) + 1)
        lr, rr = _resample(left, n), _resample(right, n)
        lanelets[rid] = {"left": members["left"], "right": members["right"], "centre": 0.5 * (lr + rr),
                         "width": float(np.hypot(*(lr - rr).T).mean())}
    if not lanelets:
        raise LaneMapError(path, "no lanelet relations (type=lanelet) in the file")

    # neighbours in the same direction: my left bound is their right bound
    by_right = {}
    for rid, ll in lanelets.items():
        by_right.setdefault(ll["right"], []).append(rid)
    left_of = {rid: [o for o in by_right.get(ll["left"], []) if o != rid] for rid, ll in lanelets.items()}
    right_of: dict[str, list[str]] = {rid: [] for rid in lanelets}
    for rid, others in left_of.items():
        for o in others:
            right_of[o].append(rid)
    parent = {rid: rid for rid in lanelets}

    def find(a: str) -> str:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for rid, others in left_of.items():
        for o in others:
            parent[find(o)] = find(rid)
    index: dict[str, int] = {}

    def index_of(rid: str, depth: int = 0) -> int:
        if depth > len(lanelets):
            raise LaneMapError(path, f"lanelet {rid}: its left/right neighbours form a loop")
        if rid not in index:
            index[rid] = 0 if not right_of[rid] else 1 + max(index_of(r, depth + 1) for r in right_of[rid])
        return index[rid]

    groups: dict[str, list[str]] = {}
    for rid in lanelets:
        groups.setdefault(find(rid), []).append(rid)
    lanes: list[Lane] = []
    for members in groups.values():
        road = "ll" + min((r for r in members if not right_of[r]), key=_id_key, default=min(members, key=_id_key))
        used: dict[int, str] = {}
        for rid in sorted(members, key=_id_key):
            k = index_of(rid)
            if k in used:
                raise LaneMapError(path, f"lanelets {used[k]} and {rid} are both lane {k} of one road (branching side neighbours are not supported)")
            used[k] = rid
            c = lanelets[rid]["centre"]
            lat, lon = plane.to_geodetic(c[:, 0], c[:, 1])
            lanes.append(Lane(f"{road}/{k}", road, k, lanelets[rid]["width"], lat, lon))
    boundaries = []
    for wid in sorted({w for ll in lanelets.values() for w in (ll["left"], ll["right"])}, key=_id_key):
        tags = ways[wid][1]
        if tags.get("type") == "virtual":  # not painted: nothing to draw
            continue
        refs = ways[wid][0]
        boundaries.append(Boundary("dashed" if tags.get("subtype") == "dashed" else "solid",
                                   np.array([nodes[r][0] for r in refs]), np.array([nodes[r][1] for r in refs])))
    lanes.sort(key=lambda l: (l.road_id, l.index))
    return LaneMap(tuple(lanes), tuple(boundaries), str(path))


def _id_key(rid: str):
    return (0, int(rid), "") if rid.lstrip("-").isdigit() else (1, 0, rid)


# --- OpenDRIVE ----------------------------------------------------------------------------------

def _xodr_to_wgs84(path: Path, origin_lat_deg: float | None, origin_lon_deg: float | None):
    """A function (x_m, y_m) -> (lat_deg, lon_deg) for the file's local coordinates."""
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise LaneMapError(path, f"not a readable OpenDRIVE XML file: {exc}") from None
    geo = root.find("header/geoReference")
    text = (geo.text or "").strip() if geo is not None else ""
    if text:
        try:
            crs = CRS.from_user_input(text)
        except CRSError as exc:
            raise LaneMapError(path, f"header geoReference is not a CRS pyproj knows: {exc}") from None
    elif origin_lat_deg is not None and origin_lon_deg is not None:
        crs = CRS.from_proj4(f"+proj=tmerc +lat_0={origin_lat_deg:.9f} +lon_0={origin_lon_deg:.9f} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs")
    else:
        raise LaneMapError(path, "no header geoReference: give the origin (lat, lon) of the file's x/y (--origin LAT,LON)")
    tr = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)

    def to_wgs84(x, y):
        lon, lat = tr.transform(np.asarray(x, float), np.asarray(y, float))
        return np.asarray(lat, float), np.asarray(lon, float)

    return to_wgs84


def import_opendrive(path: str | Path, origin_lat_deg: float | None = None, origin_lon_deg: float | None = None) -> LaneMap:
    """OpenDRIVE -> lane map of its ``driving`` lanes (needs ``pyxodr``: pip install pyxodr)."""
    path = Path(path)
    try:
        from pyxodr.road_objects.lane import TrafficOrientation
        from pyxodr.road_objects.network import RoadNetwork
    except ImportError as exc:
        raise LaneMapError(path, f"importing OpenDRIVE needs pyxodr: pip install pyxodr ({exc})") from None
    to_wgs84 = _xodr_to_wgs84(path, origin_lat_deg, origin_lon_deg)
    try:
        network = RoadNetwork(str(path), resolution=XODR_RESOLUTION_M)
        roads = network.get_roads()
    except Exception as exc:  # pyxodr raises bare ValueError/KeyError/NotImplementedError on what it cannot read
        raise LaneMapError(path, f"pyxodr could not read the file: {type(exc).__name__}: {exc}") from exc
    lanes: list[Lane] = []
    for road in roads:
        rht = road.traffic_orientation is TrafficOrientation.RIGHT
        for sec_no, section in enumerate(road.lane_sections):
            for side, side_lanes in (("R", section.right_lanes), ("L", section.left_lanes)):
                driving = [ln for ln in side_lanes if ln.lane_xml.attrib.get("type") in XODR_LANE_TYPES]  # ordered inner -> outer
                if not driving:
                    continue
                # rightmost in the driving direction: the outermost lane under right-hand traffic, the innermost under left-hand
                ordered = driving[::-1] if rht else driving
                road_id = f"{road.id}.{sec_no}{side}"
                for k, ln in enumerate(ordered):
                    try:
                        centre = np.asarray(ln.traffic_flow_line)[:, :2]
                        width = float(np.hypot(*(np.asarray(ln.boundary_line)[:, :2] - np.asarray(ln.lane_reference_line)[:, :2]).T).mean())
                    except (NotImplementedError, IndexError, ValueError) as exc:
                        raise LaneMapError(path, f"road {road.id} lane {ln.id}: {exc}") from exc
                    lat, lon = to_wgs84(centre[:, 0], centre[:, 1])
                    lanes.append(Lane(f"{road_id}/{k}", road_id, k, width, lat, lon))
    if not lanes:
        raise LaneMapError(path, f"no lanes of type {', '.join(XODR_LANE_TYPES)} in the file")
    return LaneMap(tuple(lanes), (), str(path))


def import_lane_map(path: str | Path, origin_lat_deg: float | None = None, origin_lon_deg: float | None = None) -> LaneMap:
    """Any supported lane map by its suffix: ``.geojson``/``.json`` (rtkdr-lanes), ``.osm`` (Lanelet2), ``.xodr``."""
    from rtkdr.viewer.lanes import load_lane_map

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".geojson", ".json"):
        return load_lane_map(path)
    if not path.is_file():
        raise LaneMapError(path, "no such lane map file")
    if suffix == ".osm":
        return import_lanelet2_osm(path)
    if suffix == ".xodr":
        return import_opendrive(path, origin_lat_deg, origin_lon_deg)
    raise LaneMapError(path, "unknown lane map type: expected .geojson (rtkdr-lanes), .osm (Lanelet2) or .xodr (OpenDRIVE)")

"""The lane map, format ``rtkdr-lanes`` v1 (docs/viewer.md "Lane map format").

A GeoJSON FeatureCollection whose top-level ``properties`` say
``{"format": "rtkdr-lanes", "version": 1}``. One Feature per lane: a
LineString of the lane CENTRELINE in ``[lon, lat]`` (WGS84 degrees), drawn in
the driving direction, with properties ``kind = "lane"``, ``lane_id =
"<road>/<index>"``, ``road_id``, ``index`` (0 = rightmost lane in the driving
direction) and ``width_m``. Optional ``kind = "boundary"`` LineStrings
(``style``: ``solid`` or ``dashed``) are painted lines, for drawing only.

Positions stay geodetic here; :mod:`rtkdr.viewer.matching` puts them in a plane.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rtkdr.io.errors import DriveFormatError

FORMAT = "rtkdr-lanes"
VERSION = 1
BOUNDARY_STYLES = ("solid", "dashed")
LANES_FILE = "lanes.geojson"  # the name a drive folder's lane map has


class LaneMapError(DriveFormatError):
    """A malformed lane map; the message names the file and the feature index."""


@dataclass(frozen=True)
class Lane:
    """One lane: its centreline (shape (n,), n >= 2, driving direction) and width [m]."""

    lane_id: str
    road_id: str
    index: int  # 0 = rightmost in the driving direction
    width_m: float
    lat_deg: np.ndarray
    lon_deg: np.ndarray


@dataclass(frozen=True)
class Boundary:
    """A painted lane boundary (drawing only): polyline of shape (n,)."""

    style: str  # "solid" | "dashed"
    lat_deg: np.ndarray
    lon_deg: np.ndarray


@dataclass(frozen=True)
class LaneMap:
    """A lane map: lanes (unique ``lane_id``) and optional boundaries; ``source`` names where it came from."""

    lanes: tuple[Lane, ...]
    boundaries: tuple[Boundary, ...] = ()
    source: str = ""

    def lane(self, lane_id: str) -> Lane:
        for lane in self.lanes:
            if lane.lane_id == lane_id:
                return lane
        raise KeyError(lane_id)


def _line(path: Path, i: int, geometry: Any) -> tuple[np.ndarray, np.ndarray]:
    """(lat_deg, lon_deg) of a GeoJSON LineString, checked."""
    if not isinstance(geometry, dict) or geometry.get("type") != "LineString":
        got = geometry.get("type") if isinstance(geometry, dict) else type(geometry).__name__
        raise LaneMapError(path, f"feature {i}: geometry must be a LineString, got {got!r}")
    coords = geometry.get("coordinates")
    if not isinstance(coords, list) or len(coords) < 2:
        raise LaneMapError(path, f"feature {i}: a LineString needs at least 2 [lon, lat] positions")
    try:
        arr = np.array([[float(c[0]), float(c[1])] for c in coords], dtype=float)
    except (TypeError, ValueError, IndexError) as exc:
        raise LaneMapError(path, f"feature {i}: coordinates must be [lon, lat] number pairs ({exc})") from None
    lon, lat = arr[:, 0], arr[:, 1]
    if not (np.isfinite(arr).all() and (np.abs(lat) <= 90).all() and (np.abs(lon) <= 180).all()):
        raise LaneMapError(path, f"feature {i}: coordinates out of range (they must be [lon, lat] in WGS84 degrees)")
    return lat, lon


def _lane(path: Path, i: int, feature: dict, props: dict) -> Lane:
    missing = [k for k in ("lane_id", "road_id", "index", "width_m") if k not in props]
    if missing:
        raise LaneMapError(path, f"feature {i}: lane properties missing: {', '.join(missing)}")
    lane_id, road_id, index, width = props["lane_id"], props["road_id"], props["index"], props["width_m"]
    if not isinstance(road_id, str) or not road_id:
        raise LaneMapError(path, f"feature {i}: road_id must be a non-empty string")
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise LaneMapError(path, f"feature {i}: index must be an integer >= 0 (0 = rightmost lane), got {index!r}")
    if lane_id != f"{road_id}/{index}":
        raise LaneMapError(path, f"feature {i}: lane_id must be '<road_id>/<index>' = '{road_id}/{index}', got {lane_id!r}")
    if isinstance(width, bool) or not isinstance(width, (int, float)) or not math.isfinite(width) or width <= 0:
        raise LaneMapError(path, f"feature {i}: width_m must be a positive number of metres, got {width!r}")
    lat, lon = _line(path, i, feature.get("geometry"))
    return Lane(lane_id, road_id, index, float(width), lat, lon)


def lane_map_from_geojson(doc: Any, path: str | Path = "<lane map>") -> LaneMap:
    """Parse an ``rtkdr-lanes`` v1 document (already JSON-decoded); errors name ``path`` and the feature index."""
    path = Path(path)
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise LaneMapError(path, "not a GeoJSON FeatureCollection")
    props = doc.get("properties")
    if not isinstance(props, dict) or props.get("format") != FORMAT:
        raise LaneMapError(path, f'top-level "properties" must say "format": "{FORMAT}" (is this an rtkdr lane map?)')
    if props.get("version") != VERSION:
        raise LaneMapError(path, f"{FORMAT} version {props.get('version')!r} is not supported (this rtkdr reads version {VERSION})")
    features = doc.get("features")
    if not isinstance(features, list):
        raise LaneMapError(path, '"features" must be a list')
    lanes: list[Lane] = []
    boundaries: list[Boundary] = []
    seen: dict[str, int] = {}
    for i, feature in enumerate(features):
        if not isinstance(feature, dict) or feature.get("type") != "Feature":
            raise LaneMapError(path, f"feature {i}: not a GeoJSON Feature")
        fprops = feature.get("properties")
        if not isinstance(fprops, dict):
            raise LaneMapError(path, f"feature {i}: no properties object")
        kind = fprops.get("kind")
        if kind == "lane":
            lane = _lane(path, i, feature, fprops)
            if lane.lane_id in seen:
                raise LaneMapError(path, f"feature {i}: lane_id {lane.lane_id!r} already used by feature {seen[lane.lane_id]}")
            seen[lane.lane_id] = i
            lanes.append(lane)
        elif kind == "boundary":
            style = fprops.get("style", "solid")
            if style not in BOUNDARY_STYLES:
                raise LaneMapError(path, f"feature {i}: boundary style must be one of {', '.join(BOUNDARY_STYLES)}, got {style!r}")
            lat, lon = _line(path, i, feature.get("geometry"))
            boundaries.append(Boundary(style, lat, lon))
        else:
            raise LaneMapError(path, f'feature {i}: properties.kind must be "lane" or "boundary", got {kind!r}')
    if not lanes:
        raise LaneMapError(path, "no lane features (kind = \"lane\")")
    return LaneMap(tuple(lanes), tuple(boundaries), str(path))


def load_lane_map(path: str | Path) -> LaneMap:
    """Read an ``rtkdr-lanes`` v1 GeoJSON file."""
    path = Path(path)
    if not path.is_file():
        raise LaneMapError(path, "no such lane map file")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise LaneMapError(path, f"not valid JSON: {exc.msg}", line=exc.lineno) from None
    return lane_map_from_geojson(doc, path)


def _coords(lat: np.ndarray, lon: np.ndarray) -> list[list[float]]:
    # 1e-9 deg ~ 0.1 mm: lossless for a 20 cm HD map
    return [[round(float(x), 9), round(float(y), 9)] for x, y in zip(lon, lat)]


def lane_map_geojson(lane_map: LaneMap) -> dict:
    """The ``rtkdr-lanes`` v1 document of a lane map (lanes first, then boundaries)."""
    features = [
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": _coords(l.lat_deg, l.lon_deg)},
         "properties": {"kind": "lane", "lane_id": l.lane_id, "road_id": l.road_id, "index": l.index, "width_m": round(l.width_m, 4)}}
        for l in lane_map.lanes
    ] + [
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": _coords(b.lat_deg, b.lon_deg)},
         "properties": {"kind": "boundary", "style": b.style}}
        for b in lane_map.boundaries
    ]
    return {"type": "FeatureCollection", "properties": {"format": FORMAT, "version": VERSION}, "features": features}


def write_lane_map(lane_map: LaneMap, path: str | Path) -> None:
    """Write a lane map as ``rtkdr-lanes`` v1 GeoJSON."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(lane_map_geojson(lane_map), indent=1) + "\n", encoding="utf-8")


def drive_lane_map(folder: str | Path) -> Path | None:
    """The drive folder's own lane map (``lanes.geojson``), or None."""
    p = Path(folder) / LANES_FILE
    return p if p.is_file() else None

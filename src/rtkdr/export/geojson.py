"""GeoJSON (RFC 7946) for QGIS and web maps: one LineString of the track, then optional points with properties.

Coordinates are ``[lon_deg, lat_deg]`` (WGS84, as RFC 7946 requires). Each
point carries the row's ``t_s``, UTC ``time``, ``mode``, ``status``,
``h_std_m``, ``heading_deg``, ``speed_mps``, ``gnss_trusted`` and ``faults``;
numbers the track does not have are ``null``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from rtkdr.export._time import iso_utc
from rtkdr.export.base import Exporter, ExportOptions, has_position
from rtkdr.io.track import Track

NUMBER_PROPERTIES = ("h_std_m", "heading_deg", "speed_mps")


def _num(v) -> float | None:
    v = float(v)
    return round(v, 4) if math.isfinite(v) else None


def write_geojson(track: Track, path: Path, options: ExportOptions) -> int:
    ok = has_position(track)
    idx = np.flatnonzero(ok)
    coords = [[round(float(track.lon_deg[i]), 9), round(float(track.lat_deg[i]), 9)] for i in idx.tolist()]
    features: list[dict] = []
    t = track.t_s[idx]
    line_props = {"name": "rtkdr fused track", "n_points": len(coords), "t_start_s": float(t[0]), "t_end_s": float(t[-1])}
    if len(coords) >= 2:  # a LineString needs two positions
        features.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords}, "properties": line_props})
    if options.points or len(coords) < 2:
        for k, i in enumerate(idx.tolist()):
            props = {"t_s": round(float(track.t_s[i]), 6), "time": iso_utc(float(track.t_s[i])), "mode": str(track.mode[i]), "status": str(track.status[i])}
            props.update({name: _num(getattr(track, name)[i]) for name in NUMBER_PROPERTIES})
            props["gnss_trusted"] = bool(track.gnss_trusted[i])
            props["faults"] = str(track.faults[i])
            features.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": coords[k]}, "properties": props})
    with path.open("w", encoding="utf-8") as f:
        json.dump({"type": "FeatureCollection", "features": features}, f, separators=(",", ":"), allow_nan=False)
        f.write("\n")
    return len(coords)


EXPORTER = Exporter(".geojson", "GeoJSON", "QGIS / web maps: a LineString plus one point per row with its properties", write_geojson)

"""KML 2.2 for Google Earth: the track as lines coloured by the estimator's mode, optional timed points.

One ``Placemark``/``LineString`` per run of rows with the same mode (each run
starts at the previous run's last point, so the line has no breaks), styled
``mode-gnss`` / ``mode-blend`` / ``mode-dr`` / ``mode-init``. KML colours are
``aabbggrr``. Coordinates are ``lon,lat,0`` [deg] (clamped to the ground).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from rtkdr.export._time import iso_utc
from rtkdr.export.base import Exporter, ExportOptions, has_position
from rtkdr.io.track import Track

KML_NS = "http://www.opengis.net/kml/2.2"
# mode -> (KML colour aabbggrr, what the mode means); the same hues as the viewer's legend
MODE_STYLES: dict[str, tuple[str, str]] = {
    "gnss": ("ff00c000", "GNSS trusted: position follows the fixes"),
    "blend": ("ff00c8ff", "blending from dead reckoning back to GNSS"),
    "dr": ("ff0000ff", "dead reckoning only (GNSS absent or rejected)"),
    "init": ("ff909090", "initialising"),
}
OTHER_STYLE = ("ffff00ff", "other mode")


def _el(parent: ET.Element, tag: str, text: str | None = None, **attrs: str) -> ET.Element:
    e = ET.SubElement(parent, f"{{{KML_NS}}}{tag}", attrs)
    if text is not None:
        e.text = text
    return e


def _coords(lat: np.ndarray, lon: np.ndarray) -> str:
    return " ".join(f"{x:.9f},{y:.9f},0" for x, y in zip(lon.tolist(), lat.tolist()))


def mode_runs(mode: np.ndarray) -> list[tuple[int, int, str]]:
    """(start, stop, mode) for each run of equal modes, stop exclusive."""
    runs: list[tuple[int, int, str]] = []
    start = 0
    for i in range(1, len(mode) + 1):
        if i == len(mode) or mode[i] != mode[start]:
            runs.append((start, i, str(mode[start])))
            start = i
    return runs


def write_kml(track: Track, path: Path, options: ExportOptions) -> int:
    ET.register_namespace("", KML_NS)
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = _el(root, "Document")
    _el(doc, "name", "rtkdr fused track")
    _el(doc, "description", "colour by mode: " + "; ".join(f"{m}: {d}" for m, (_, d) in MODE_STYLES.items()))
    for mode, (colour, _) in {**MODE_STYLES, "other": OTHER_STYLE}.items():
        style = _el(doc, "Style", id=f"mode-{mode}")
        icon = _el(style, "IconStyle")  # the KML 2.2 schema orders IconStyle before LineStyle
        _el(icon, "color", colour)
        _el(icon, "scale", "0.4")
        line = _el(style, "LineStyle")
        _el(line, "color", colour)
        _el(line, "width", "4")
    ok = has_position(track)
    idx = np.flatnonzero(ok)
    lat, lon, mode = track.lat_deg[idx], track.lon_deg[idx], track.mode[idx]
    lines = _el(doc, "Folder")
    _el(lines, "name", "track by mode")
    for start, stop, m in mode_runs(mode):
        lo = max(start - 1, 0)  # join to the previous run
        if stop - lo < 2:
            continue
        pm = _el(lines, "Placemark")
        _el(pm, "name", f"{m} {track.t_s[idx[start]]:.1f}-{track.t_s[idx[stop - 1]]:.1f} s")
        _el(pm, "styleUrl", f"#mode-{m if m in MODE_STYLES else 'other'}")
        ls = _el(pm, "LineString")
        _el(ls, "tessellate", "1")
        _el(ls, "coordinates", _coords(lat[lo:stop], lon[lo:stop]))
    if options.points:
        pts = _el(doc, "Folder")
        _el(pts, "name", "points")
        _el(pts, "visibility", "0")  # thousands of icons: off until asked for
        for i in idx.tolist():
            m = str(track.mode[i])
            pm = _el(pts, "Placemark")
            _el(pm, "visibility", "0")
            ts = _el(pm, "TimeStamp")
            _el(ts, "when", iso_utc(float(track.t_s[i])))
            _el(pm, "styleUrl", f"#mode-{m if m in MODE_STYLES else 'other'}")
            ext = _el(pm, "ExtendedData")
            for name, value in (("t_s", f"{track.t_s[i]:.3f}"), ("mode", m), ("h_std_m", track.h_std_m[i]), ("heading_deg", track.heading_deg[i])):
                if isinstance(value, float) or isinstance(value, np.floating):
                    if not math.isfinite(float(value)):
                        continue
                    value = f"{float(value):.3f}"
                data = _el(ext, "Data", name=name)
                _el(data, "value", str(value))
            point = _el(pm, "Point")
            _el(point, "coordinates", _coords(track.lat_deg[i:i + 1], track.lon_deg[i:i + 1]))
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return int(ok.sum())


EXPORTER = Exporter(".kml", "KML 2.2", "Google Earth: lines coloured by mode (gnss/blend/dr/init), optional timed points", write_kml)

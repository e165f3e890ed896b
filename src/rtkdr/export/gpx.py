"""GPX 1.1 (topografix.com/GPX/1/1): one track, one segment, one point per row with a position.

Written with the standard library's XML writer: ``trkpt`` lat/lon [deg] and
``time`` (UTC); the fused heading, mode and h_std_m go into ``<extensions>``
under an rtkdr namespace, which GPX 1.1 allows.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from rtkdr.export.base import Exporter, ExportOptions, has_position
from rtkdr.export._time import iso_utc
from rtkdr.io.track import Track

GPX_NS = "http://www.topografix.com/GPX/1/1"
RTKDR_NS = "https://github.com/rtkdr/rtkdr/gpx-extensions/1"
SCHEMA_LOCATION = f"{GPX_NS} http://www.topografix.com/GPX/1/1/gpx.xsd"


def write_gpx(track: Track, path: Path, options: ExportOptions) -> int:
    ET.register_namespace("", GPX_NS)
    ET.register_namespace("rtkdr", RTKDR_NS)
    root = ET.Element(f"{{{GPX_NS}}}gpx", {"version": "1.1", "creator": "rtkdr"})
    root.set("{http://www.w3.org/2001/XMLSchema-instance}schemaLocation", SCHEMA_LOCATION)
    trk = ET.SubElement(root, f"{{{GPX_NS}}}trk")
    ET.SubElement(trk, f"{{{GPX_NS}}}name").text = "rtkdr fused track"
    seg = ET.SubElement(trk, f"{{{GPX_NS}}}trkseg")
    ok = has_position(track)
    for i in np.flatnonzero(ok).tolist():
        pt = ET.SubElement(seg, f"{{{GPX_NS}}}trkpt", {"lat": f"{track.lat_deg[i]:.9f}", "lon": f"{track.lon_deg[i]:.9f}"})
        ET.SubElement(pt, f"{{{GPX_NS}}}time").text = iso_utc(float(track.t_s[i]))
        ext = ET.SubElement(pt, f"{{{GPX_NS}}}extensions")
        ET.SubElement(ext, f"{{{RTKDR_NS}}}mode").text = str(track.mode[i])
        for tag, value in (("heading_deg", track.heading_deg[i]), ("h_std_m", track.h_std_m[i]), ("speed_mps", track.speed_mps[i])):
            if math.isfinite(float(value)):
                ET.SubElement(ext, f"{{{RTKDR_NS}}}{tag}").text = f"{float(value):.4f}"
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return int(ok.sum())


EXPORTER = Exporter(".gpx", "GPX 1.1", "GPS exchange format: one track of timed points (most map tools)", write_gpx)

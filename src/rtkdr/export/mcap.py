"""MCAP (mcap.dev) for Foxglove: the live map's channels written from a track, for offline viewing.

The channels of :mod:`rtkdr.live.channels` -- ``/rtkdr/pose``
(foxglove.LocationFix, shown on Foxglove's Map panel) and ``/rtkdr/status``
(mode, h_std, heading, speed) -- JSON-encoded with JSON schemas, one message
each per row (the pose only where the row has a position), log time = the
row's UTC time in ns. Written with the ``mcap`` package (``pip install mcap``),
zstd-compressed chunks when ``zstandard`` is installed.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from rtkdr.export.base import Exporter, ExportError, ExportOptions, has_position
from rtkdr.io.track import Track


def write_mcap(track: Track, path: Path, options: ExportOptions) -> int:
    # here, not at the top: importing rtkdr.live loads the whole live stack (CAN, serial), and listing
    # the export formats (rtkdr --help) must not
    from rtkdr.live.channels import POSE_TOPIC, STATUS_TOPIC, pose_message, schema_bytes, status_message, time_ns

    try:
        from mcap.writer import Writer
    except ImportError:
        raise ExportError("writing .mcap needs the mcap package: pip install mcap (or rtkdr[live])") from None
    ok = has_position(track)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="rtkdr")
        ids = {}
        for topic in (POSE_TOPIC, STATUS_TOPIC):
            name, data = schema_bytes(topic)
            sid = w.register_schema(name=name, encoding="jsonschema", data=data)
            ids[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        seq = 0
        for i in range(len(track)):
            t = float(track.t_s[i])
            ns = time_ns(t)
            if ok[i]:
                msg = pose_message(t, float(track.lat_deg[i]), float(track.lon_deg[i]), math.nan, float(track.h_std_m[i]))
                w.add_message(ids[POSE_TOPIC], log_time=ns, publish_time=ns, sequence=seq, data=json.dumps(msg).encode())
                seq += 1
            msg = status_message(t, str(track.mode[i]), str(track.status[i]), float(track.h_std_m[i]),
                                 float(track.heading_deg[i]), float(track.speed_mps[i]))
            w.add_message(ids[STATUS_TOPIC], log_time=ns, publish_time=ns, sequence=seq, data=json.dumps(msg).encode())
            seq += 1
        w.finish()
    return int(np.count_nonzero(ok))


EXPORTER = Exporter(".mcap", "MCAP", "Foxglove MCAP: /rtkdr/pose (LocationFix, Map panel) and /rtkdr/status, JSON", write_mcap)

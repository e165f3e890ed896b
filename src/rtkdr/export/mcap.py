"""MCAP (mcap.dev) for Foxglove: the live map's channels written from a track, for offline viewing.

The channels of :mod:`rtkdr.live.channels` -- ``/rtkdr/pose``
(foxglove.LocationFix, shown on Foxglove's Map panel) and ``/rtkdr/status``
(mode, h_std, heading, speed) -- JSON-encoded with JSON schemas, one message
each per row (the pose only where the row has a position), log time = the
row's UTC time in ns. Written with the ``mcap`` package (``pip install mcap``),
zstd-compressed chunks when ``zstandard`` is installed.

Height: a track has none (rtkdr estimates the horizontal position only).
Given the drive's fixes (``heights=heights_for_track(track, fixes)``), each
pose carries the ellipsoidal height of the last fix at or before its time, as
the live map does, with that fix's vertical std (``VERTICAL_PER_HORIZONTAL``
x its horizontal std where the receiver gives none); without them the
altitude is marked unknown (variance ``UNKNOWN_VARIANCE_M2``), never claimed
exactly known as 0.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from rtkdr.export.base import Exporter, ExportError, ExportOptions, has_position
from rtkdr.io.track import Track


def heights_for_track(track: Track, fixes) -> tuple[np.ndarray, np.ndarray]:
    """(height_m, std_up_m) per track row: the last fix at or before the row's time (nan before the first fix, or a
    fix older than MAX_HEIGHT_AGE_S); the std from the fix's horizontal std (VERTICAL_PER_HORIZONTAL; nan if none)."""
    from rtkdr.live.channels import VERTICAL_PER_HORIZONTAL

    ok = [g for g in fixes if math.isfinite(g.height_m)]
    t_fix = np.array([g.t_s for g in ok], float)
    h = np.array([g.height_m for g in ok], float)
    hs = np.array([g.h_std_m for g in ok], float) * VERTICAL_PER_HORIZONTAL
    t = np.asarray(track.t_s, float)
    i = np.searchsorted(t_fix, t, side="right") - 1
    valid = (i >= 0) & (t - t_fix[np.clip(i, 0, None)] <= MAX_HEIGHT_AGE_S) if len(ok) else np.zeros(len(t), bool)
    j = np.clip(i, 0, None)
    height = np.where(valid, h[j] if len(ok) else np.nan, np.nan)
    std = np.where(valid, hs[j] if len(ok) else np.nan, np.nan)
    return height, std


MAX_HEIGHT_AGE_S = 10.0  # a fix's height stands for the rows up to this long after it (a tunnel: unknown beyond)


def write_mcap(track: Track, path: Path, options: ExportOptions,
               heights: tuple[np.ndarray, np.ndarray] | None = None) -> int:
    # here, not at the top: importing rtkdr.live loads the whole live stack (CAN, serial), and listing
    # the export formats (rtkdr --help) must not
    from rtkdr.live.channels import POSE_TOPIC, STATUS_TOPIC, pose_message, schema_bytes, status_message, time_ns

    try:
        from mcap.writer import Writer
    except ImportError:
        raise ExportError("writing .mcap needs the mcap package: pip install mcap (or rtkdr[live])") from None
    if heights is None and options.fixes:
        heights = heights_for_track(track, options.fixes)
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
                alt, std_up = (float(heights[0][i]), float(heights[1][i])) if heights is not None else (math.nan, math.nan)
                msg = pose_message(t, float(track.lat_deg[i]), float(track.lon_deg[i]), alt, float(track.h_std_m[i]), std_up)
                w.add_message(ids[POSE_TOPIC], log_time=ns, publish_time=ns, sequence=seq, data=json.dumps(msg).encode())
                seq += 1
            msg = status_message(t, str(track.mode[i]), str(track.status[i]), float(track.h_std_m[i]),
                                 float(track.heading_deg[i]), float(track.speed_mps[i]))
            w.add_message(ids[STATUS_TOPIC], log_time=ns, publish_time=ns, sequence=seq, data=json.dumps(msg).encode())
            seq += 1
        w.finish()
    return int(np.count_nonzero(ok))


EXPORTER = Exporter(".mcap", "MCAP", "Foxglove MCAP: /rtkdr/pose (LocationFix, Map panel) and /rtkdr/status, JSON", write_mcap)

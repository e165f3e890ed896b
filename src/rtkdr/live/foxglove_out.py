"""``--foxglove ws://127.0.0.1:8765``: the live map, over the Foxglove WebSocket protocol (foxglove-sdk).

Publishes :mod:`rtkdr.live.channels` (fused pose, GNSS fixes, status) so
Foxglove (app or web, "Open connection" -> Foxglove WebSocket) shows the
position on its Map panel and h_std / speed / mode in plots, live. The
server binds the URL's host (127.0.0.1 by default: reach it over an SSH
tunnel from the laptop; binding 0.0.0.0 is the user's explicit choice).
Port 0 picks a free port (``.port``). Logging never blocks the estimator
(the SDK queues per client and drops for a slow one).

Both subprotocol names are accepted: ``foxglove.sdk.v1`` (the SDK's) and
the standard ``foxglove.websocket.v1`` (Lichtblick, older Foxglove), which
the SDK alone refuses with HTTP 400: the SDK server listens on an internal
loopback port behind :class:`rtkdr.live.ws_proxy.SubprotocolProxy`, which
binds the user's address and maps the name in the handshake.
"""

from __future__ import annotations

import math
from typing import Any
from urllib.parse import urlsplit

from rtkdr.live.channels import (GNSS_TOPIC, POSE_TOPIC, STATUS_TOPIC, location_fix, output_status_message, pose_message,
                                 schema_bytes, time_ns)
from rtkdr.live.ws_proxy import SubprotocolProxy

SDK_SUBPROTOCOL = "foxglove.sdk.v1"
SUBPROTOCOL_ALIASES = {"foxglove.websocket.v1": SDK_SUBPROTOCOL}  # the standard name, same messages


def parse_ws_url(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    if parts.scheme != "ws" or not parts.hostname:
        raise ValueError(f"--foxglove {url!r}: expected ws://127.0.0.1:8765")
    try:
        port = parts.port if parts.port is not None else 8765
    except ValueError:
        raise ValueError(f"--foxglove {url!r}: the port must be a number") from None
    return parts.hostname, port


class FoxgloveOutput:
    """A Foxglove WebSocket server with the three channels; ``publish(OutputFix)``, ``gnss(GnssFix)``, ``close()``."""

    name = "foxglove"

    def __init__(self, url: str):
        import foxglove

        host, port = parse_ws_url(url)
        self.context = foxglove.Context()  # own context: several sessions in one process never share channels
        # the SDK on a free loopback port; the proxy binds what the user asked for (see the module docstring)
        self.server = foxglove.start_server(name="rtkdr live", host="127.0.0.1", port=0, context=self.context)
        try:
            self.proxy = SubprotocolProxy(host, port, int(self.server.port), SUBPROTOCOL_ALIASES)
        except OSError:
            self.server.stop()
            raise
        self.port = self.proxy.port
        self.host = host
        self.channels = {}
        for topic in (POSE_TOPIC, GNSS_TOPIC, STATUS_TOPIC):
            name, data = schema_bytes(topic)
            schema = foxglove.Schema(name=name, encoding="jsonschema", data=data)
            self.channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="json", context=self.context)
        self.published = 0
        self.error = ""

    def publish(self, o: Any) -> None:
        t = time_ns(o.t_s)
        if math.isfinite(o.lat_deg) and math.isfinite(o.lon_deg):
            self.channels[POSE_TOPIC].log(pose_message(o.t_s, o.lat_deg, o.lon_deg, o.last_height_m, o.h_std_m), log_time=t)
        self.channels[STATUS_TOPIC].log(output_status_message(o), log_time=t)  # trust and faults included
        self.published += 1

    def gnss(self, g: Any) -> None:
        self.channels[GNSS_TOPIC].log(location_fix(g.t_s, g.lat_deg, g.lon_deg, g.height_m, g.std_east_m, g.std_north_m, "gnss"),
                                      log_time=time_ns(g.t_s))

    def close(self) -> None:
        self.proxy.close()
        self.server.stop()

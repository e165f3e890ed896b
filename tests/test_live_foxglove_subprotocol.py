"""``--foxglove`` for every client: the standard ``foxglove.websocket.v1`` subprotocol beside the SDK's ``foxglove.sdk.v1``.

Two plain ``websockets`` clients (one per subprotocol name, at the same time)
on one live session: each must be answered with the name it offered, get
serverInfo + advertise, subscribe to ``/rtkdr/pose`` and receive the same
fused positions. Before the front proxy, foxglove-sdk answered the
``foxglove.websocket.v1`` client with HTTP 400.
"""

from __future__ import annotations

import json
import struct
import time

import pytest

websockets = pytest.importorskip("websockets", reason="websockets not installed (the [test] extra)")
pytest.importorskip("foxglove", reason="foxglove-sdk not installed")

from websockets.exceptions import InvalidStatus  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

from test_live_common import DATA, can_map_for  # noqa: E402

from rtkdr.io.drive import load_drive  # noqa: E402
from rtkdr.live import LiveConfig, LiveLoop  # noqa: E402
from rtkdr.live.channels import POSE_TOPIC  # noqa: E402
from rtkdr.live.feed import fix_sentences  # noqa: E402

N_POSES = 60


def _subscribe_pose(ws) -> int:
    info = json.loads(ws.recv(5))
    assert info["op"] == "serverInfo"
    adv = json.loads(ws.recv(5))
    assert adv["op"] == "advertise"
    pose = next(c for c in adv["channels"] if c["topic"] == POSE_TOPIC)
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": pose["id"]}]}))
    return 7


def _poses(ws, sub: int, n: int, deadline: float) -> dict[int, dict]:
    got: dict[int, dict] = {}
    while len(got) < n and time.monotonic() < deadline:
        try:
            m = ws.recv(0.5)
        except TimeoutError:
            continue
        if isinstance(m, bytes) and m[0] == 0x01:
            s, log_ns = struct.unpack_from("<IQ", m, 1)
            assert s == sub
            got[log_ns] = json.loads(m[13:])
    return got


def test_websocket_v1_and_sdk_v1_clients_both_get_the_pose(tmp_path):
    drive = load_drive(DATA)
    nmea = tmp_path / "gnss.nmea"
    nmea.write_bytes(b"".join(fix_sentences(g) for g in drive.gnss))
    cfg = LiveConfig(gnss_url=f"file://{nmea}", can_url=f"file://{DATA / 'can.log'}", can_map=can_map_for(DATA),
                     foxglove_url="ws://127.0.0.1:0", speed=2.0)
    loop = LiveLoop(cfg)
    loop.start()
    try:
        fox = loop.extra_outputs[0]
        url = f"ws://127.0.0.1:{fox.port}"
        with connect(url, subprotocols=["foxglove.websocket.v1"], open_timeout=5) as old, \
                connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=5) as new:
            assert old.subprotocol == "foxglove.websocket.v1"  # answered with the name it offered
            assert new.subprotocol == "foxglove.sdk.v1"
            sub_old, sub_new = _subscribe_pose(old), _subscribe_pose(new)
            deadline = time.monotonic() + 10.0
            got_old = _poses(old, sub_old, N_POSES, deadline)
            got_new = _poses(new, sub_new, N_POSES, deadline)
        # a client offering a name neither side knows is still refused (the proxy passes the SDK's answer through)
        with pytest.raises(InvalidStatus) as refused:
            connect(url, subprotocols=["not.a.protocol"], open_timeout=5)
        assert refused.value.response.status_code == 400
        assert fox.proxy.aliased == 1 and fox.proxy.connections == 3
    finally:
        loop.stop()
    assert len(got_old) >= N_POSES and len(got_new) >= N_POSES
    common = set(got_old) & set(got_new)
    assert len(common) >= N_POSES // 2  # the same outputs reached both
    for t in common:
        assert got_old[t] == got_new[t]
        assert 37.0 < got_old[t]["latitude"] < 38.5 and -123.0 < got_old[t]["longitude"] < -121.5

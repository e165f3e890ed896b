"""The live map: ``--foxglove`` (Foxglove WebSocket, foxglove-sdk) read by an independent client; ``.mcap`` export read back.

The WebSocket client is websocket-client speaking the Foxglove protocol by
hand (subprotocol ``foxglove.sdk.v1``: serverInfo, advertise, subscribe,
binary message data ``0x01 | subscription u32 | log time u64 | JSON``), so
the test does not trust the SDK to read what it wrote. The MCAP file is read
with the mcap package's reader.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import time

import pytest

websocket = pytest.importorskip("websocket", reason="websocket-client not installed")
pytest.importorskip("foxglove", reason="foxglove-sdk not installed")

from test_live_common import DATA, can_map_for  # noqa: E402

from rtkdr.io.drive import load_drive  # noqa: E402
from rtkdr.io.track import write_track_csv  # noqa: E402
from rtkdr.live import LiveConfig, LiveLoop  # noqa: E402
from rtkdr.live.channels import GNSS_TOPIC, LOCATION_FIX, POSE_TOPIC, STATUS_TOPIC  # noqa: E402
from rtkdr.live.feed import fix_sentences  # noqa: E402
from rtkdr.replay import params_for_drive, run_drive  # noqa: E402

RTKDR = [sys.executable, "-m", "rtkdr.cli.main"]


def test_foxglove_websocket_publishes_pose_fixes_and_status(tmp_path):
    drive = load_drive(DATA)
    nmea = tmp_path / "gnss.nmea"
    nmea.write_bytes(b"".join(fix_sentences(g) for g in drive.gnss))
    outputs = {}
    cfg = LiveConfig(gnss_url=f"file://{nmea}", can_url=f"file://{DATA / 'can.log'}", can_map=can_map_for(DATA),
                     foxglove_url="ws://127.0.0.1:0", speed=4.0)
    loop = LiveLoop(cfg, on_output=lambda s, o: outputs.setdefault(round(o.t_s * 1e9), o),
                    on_heartbeat=lambda o: outputs.setdefault(round(o.t_s * 1e9), o))  # gnss-only before the first step
    loop.start()
    got: dict[str, list] = {POSE_TOPIC: [], GNSS_TOPIC: [], STATUS_TOPIC: []}
    try:
        fox = loop.extra_outputs[0]
        assert fox.host == "127.0.0.1"
        ws = websocket.create_connection(f"ws://127.0.0.1:{fox.port}", subprotocols=["foxglove.sdk.v1"], timeout=5)
        info = json.loads(ws.recv())
        assert info["op"] == "serverInfo"
        adv = json.loads(ws.recv())
        assert adv["op"] == "advertise"
        chans = {c["topic"]: c for c in adv["channels"]}
        assert set(chans) == set(got) and chans[POSE_TOPIC]["schemaName"] == LOCATION_FIX
        assert chans[POSE_TOPIC]["encoding"] == "json" and chans[POSE_TOPIC]["schemaEncoding"] == "jsonschema"
        subs = {k: c["id"] for k, c in enumerate(adv["channels"], start=1)}
        topic_of = {k: adv["channels"][k - 1]["topic"] for k in subs}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": k, "channelId": cid} for k, cid in subs.items()]}))
        deadline = time.monotonic() + 8.0
        ws.settimeout(1.0)
        while time.monotonic() < deadline and len(got[POSE_TOPIC]) < 300:
            try:
                m = ws.recv()
            except websocket.WebSocketTimeoutException:
                continue
            if isinstance(m, bytes) and m[0] == 0x01:
                sub, log_ns = struct.unpack_from("<IQ", m, 1)
                got[topic_of[sub]].append((log_ns, json.loads(m[13:])))
        ws.close()
    finally:
        loop.stop()
    assert len(got[POSE_TOPIC]) >= 300 and len(got[STATUS_TOPIC]) >= 300 and len(got[GNSS_TOPIC]) >= 20
    checked = 0
    for log_ns, msg in got[POSE_TOPIC]:
        o = outputs[log_ns]
        assert msg["timestamp"]["sec"] * 10**9 + msg["timestamp"]["nsec"] == log_ns
        assert msg["latitude"] == o.lat_deg and msg["longitude"] == o.lon_deg
        if o.h_std_m == o.h_std_m:
            assert abs(msg["position_covariance"][0] + msg["position_covariance"][4] - o.h_std_m ** 2) < 1e-9
            assert msg["position_covariance_type"] == 2
        else:  # a fix without std (gnss-only heartbeat): covariance unknown
            assert msg["position_covariance_type"] == 0
        checked += 1
    assert checked >= 300
    # the status carries the output's trust and faults (issue 28: faults reach every output), as CAN and NMEA do
    for log_ns, msg in got[STATUS_TOPIC]:
        o = outputs[log_ns]
        assert msg["trusted"] == o.trusted and msg["faults"] == list(o.faults)
    assert any(msg["faults"] for _, msg in got[STATUS_TOPIC])  # e.g. the engine's clock-offset flag on this drive
    modes = {msg["mode"] for _, msg in got[STATUS_TOPIC]}
    assert modes <= {"init", "gnss", "blend", "dr", "gnss-only"} and ("gnss" in modes or "blend" in modes)
    fixes = {round(g.t_s * 1e9): g for g in drive.gnss}
    for log_ns, msg in got[GNSS_TOPIC]:
        g = fixes[log_ns]
        assert abs(msg["latitude"] - g.lat_deg) < 1e-9 and abs(msg["longitude"] - g.lon_deg) < 1e-9


def test_mcap_export_reads_back(tmp_path):
    from mcap.reader import make_reader

    drive = load_drive(DATA)
    track = run_drive(drive, params_for_drive(drive)).track
    write_track_csv(track, tmp_path / "track.csv")
    r = subprocess.run(RTKDR + ["export", str(tmp_path / "track.csv"), "-o", str(tmp_path / "out" / "drive.mcap")],
                       capture_output=True, timeout=120)
    assert r.returncode == 0, r.stderr.decode()
    with open(tmp_path / "out" / "drive.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {POSE_TOPIC, STATUS_TOPIC}
        assert summary.schemas[topics[POSE_TOPIC].schema_id].name == LOCATION_FIX
        poses, status = [], []
        for schema, channel, message in reader.iter_messages():
            (poses if channel.topic == POSE_TOPIC else status).append((message.log_time, json.loads(message.data)))
    valid = [i for i in range(len(track)) if track.lat_deg[i] == track.lat_deg[i]]
    assert len(status) == len(track) and len(poses) == len(valid)
    for (log_ns, msg), i in zip(poses, valid):
        assert abs(log_ns - track.t_s[i] * 1e9) < 1e3
        assert abs(msg["latitude"] - track.lat_deg[i]) < 1e-9 and abs(msg["longitude"] - track.lon_deg[i]) < 1e-9
    assert [m["mode"] for _, m in status] == [str(m) for m in track.mode]

"""python-can options on bus URLs (input and output), and udp_multicast CAN inside a network namespace.

udp_multicast crosses processes, but on a normal host its multicast route
leaves the machine; the test makes a network namespace (``ip netns``, root
only) with just ``lo`` up and multicast routed to it, and runs everything in
there; it is skipped with the reason where that is not possible.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import can
import pytest

from rtkdr.io.drive import load_drive
from rtkdr.live.sources import SourceUrlError, open_bus, parse_bus_url, parse_can_url
from test_live_common import DATA

HERE = Path(__file__).resolve().parent


def test_bus_url_options_are_python_can_keywords():
    u = parse_can_url("socketcan:can0?bitrate=500000&fd=false")
    assert (u.interface, u.channel, u.bus_kwargs) == ("socketcan", "can0", {"bitrate": 500000, "fd": False})
    u = parse_bus_url("pcan:PCAN_USBBUS1?bitrate=500000", "--can-out")
    assert (u.interface, u.channel, u.bus_kwargs) == ("pcan", "PCAN_USBBUS1", {"bitrate": 500000})
    u = parse_can_url("udp_multicast:239.74.163.2?port=43113&hop_limit=0")
    assert (u.channel, u.bus_kwargs) == ("239.74.163.2", {"port": 43113, "hop_limit": 0})
    for bad, needle in (("socketcan", "expected socketcan:can0"), ("virtual:x?channel=y", "before '?'"),
                        ("virtual:x?1a=2", "not a python-can keyword")):
        with pytest.raises(SourceUrlError, match=needle):
            parse_can_url(bad)
    # the options reach can.Bus: a virtual bus sending with preserve_timestamps keeps the sender's stamp
    tag = uuid.uuid4().hex[:8]
    rx = can.Bus(interface="virtual", channel=f"url-{tag}")
    tx = open_bus(parse_bus_url(f"virtual:url-{tag}?preserve_timestamps=true", "--can-out"))
    try:
        tx.send(can.Message(timestamp=123.25, arbitration_id=0x24, data=b"\x00" * 8, is_extended_id=False))
        assert rx.recv(2.0).timestamp == 123.25
    finally:
        rx.shutdown()
        tx.shutdown()


def _netns_possible() -> str:
    if os.geteuid() != 0:
        return "needs root for ip netns"
    if shutil.which("ip") is None:
        return "no ip command (iproute2)"
    return ""


@pytest.mark.skipif(bool(_netns_possible()), reason=_netns_possible() or "ok")
def test_udp_multicast_in_and_out_in_a_network_namespace(tmp_path):
    ns = f"rtkdr-test-{uuid.uuid4().hex[:8]}"
    made = subprocess.run(["ip", "netns", "add", ns], capture_output=True)
    if made.returncode != 0:
        pytest.skip(f"ip netns add failed: {made.stderr.decode().strip()}")
    try:
        for cmd in (["ip", "link", "set", "lo", "up"], ["ip", "route", "add", "224.0.0.0/4", "dev", "lo"]):
            subprocess.run(["ip", "netns", "exec", ns, *cmd], check=True, capture_output=True)
        env = dict(os.environ, PYTHONPATH=str(HERE) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        r = subprocess.run(["ip", "netns", "exec", ns, sys.executable, str(HERE / "live_netns_child.py"), str(tmp_path / "rec")],
                           capture_output=True, timeout=120, env=env)
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
    assert r.returncode == 0, r.stderr.decode()[-3000:]
    res = json.loads(r.stdout.decode().strip().splitlines()[-1])
    assert res["rc"] == 0, res["stderr"]  # SIGTERM: a clean stop
    # one output set (4 frames) per wheel-speed frame that went in, over udp_multicast both ways (plus the
    # heartbeats while no frame had come yet: no speed in those)
    speeds = [v for v in res["speeds"] if v != 0.0]
    assert len(speeds) == res["wheel_frames"] > 200, res
    assert res["out_frames"] == 4 * res["motion"]
    assert 5.0 < sum(speeds) / len(speeds) < 35.0  # the RAV4 joining the highway, m/s
    rec = load_drive(tmp_path / "rec")
    assert len(rec.wheels) == res["wheel_frames"]


def test_a_drive_table_is_not_a_gnss_stream():
    """--gnss file://gnss.csv sat in init for ever (every line 'non-NMEA'), and its record had no GNSS to replay."""
    from rtkdr.live.sources import parse_gnss_url

    with pytest.raises(SourceUrlError, match=r"a csv table is a drive folder's, not a receiver log"):
        parse_gnss_url("file:///data/drive/gnss.csv")
    assert parse_gnss_url("file:///data/drive/gnss.nmea").kind == "file"


def test_a_paced_gnss_file_is_not_silent_while_it_hands_on_fixes(tmp_path):
    """A file is read in one chunk and its fixes handed on at their pace: the source is receiving all along
    (a --speed 1 replay showed 'gnss silent' on 24 of 30 status lines)."""
    import threading
    import time

    from test_live_common import DATA

    from rtkdr.io.drive import load_drive
    from rtkdr.io.readers import ReaderContext
    from rtkdr.live.clock import Pacer, RealClock
    from rtkdr.live.feed import fix_sentences
    from rtkdr.live.sources import GnssSource, SourceTiming
    from rtkdr.live.status import SourceState

    nmea = tmp_path / "gnss.nmea"
    nmea.write_bytes(b"".join(fix_sentences(g) for g in load_drive(DATA).gnss[:40]))  # 4 s at 10 Hz
    got = []
    clock = RealClock()
    src = GnssSource(f"file://{nmea}", lambda r, t: got.append(r), clock, SourceTiming(), ReaderContext(), Pacer(clock, 1.0))
    thread = threading.Thread(target=src.run, daemon=True)
    thread.start()
    time.sleep(2.0)
    state = src.snapshot(silence_timeout_s=0.5).state
    src.stop_event.set()
    thread.join(timeout=10)
    assert 5 < len(got) < 40 and state != SourceState.SILENT, (len(got), state)

"""NTRIP corrections: a local caster on 127.0.0.1 -> rtkdr's client -> the receiver's port (a pty), byte for byte.

The caster (:class:`rtkdr.live.caster.LocalCaster`) serves synthetic RTCM3
(1005/1006 station messages and 4094 messages of observation size, seeded;
no RTCM recording ships with rtkdr) and records the GGA a client uploads.
The receiver stand-in is the pty master: what rtkdr writes to the port must
be exactly what the caster sent. Real clock, every wait bounded.
"""

from __future__ import annotations

import os
import select
import threading
import time

import pytest
from pynmeagps import NMEAReader

from test_live_common import DATA, PtyReceiver, VirtualCan, collect_can_outputs

from rtkdr.io.drive import load_drive
from rtkdr.live import LiveConfig, LiveLoop
from rtkdr.live.caster import LocalCaster, synthetic_rtcm
from rtkdr.live.feed import fix_sentences
from rtkdr.live.ntrip import NtripUrlError, RtcmFramer, parse_ntrip_url
from rtkdr.live.outputs import GNSS_ID, STATUS_ID, load_output_dbc
from rtkdr.live.status import SourceState

WAIT_S = 15.0


class PortReader:
    """Reads what the loop writes to the receiver (the pty master side) in a thread."""

    def __init__(self, fd: int):
        self.fd = fd
        self.data = bytearray()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self.fd], [], [], 0.05)
            if r:
                try:
                    self.data += os.read(self.fd, 65536)
                except OSError:
                    return

    def close(self) -> None:
        self._stop.set()
        self._t.join(5)


def _until(pred, what: str, timeout_s: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def fixes():
    return load_drive(DATA).gnss[:60]


def test_ntrip_url_errors():
    u = parse_ntrip_url("ntrip://me:s%40cret@127.0.0.1:2102/MOUNT1?gga=5&version=1")
    assert (u.host, u.port, u.mount, u.user, u.password, u.gga_every_s, u.version) == ("127.0.0.1", 2102, "MOUNT1", "me", "s@cret", 5.0, 1)
    assert parse_ntrip_url("ntrip://caster.example/M").port == 2101
    assert "***" in u.redacted() and "cret" not in u.redacted()
    for bad, needle in (("http://x/M", "expected ntrip://"), ("ntrip://x:2101/", "mount point"),
                        ("ntrip://x:port/M", "must be a number"), ("ntrip://x/M?gga=-1", ">= 0"),
                        ("ntrip://x/M?foo=1", "unknown option"), ("ntrip://x/M?version=3", "version")):
        with pytest.raises(NtripUrlError, match=needle):
            parse_ntrip_url(bad)


def test_rtcm_framer_resynchronises_and_counts():
    frames = synthetic_rtcm(3, seed=7)
    corrupt = bytearray(frames[1])
    corrupt[10] ^= 0xFF
    stream = b"\x00junk" + frames[0] + bytes(corrupt) + frames[2] + frames[3][:5]
    f = RtcmFramer()
    out = [f.feed(stream[i:i + 7]) for i in range(0, len(stream), 7)]
    got = [fr for chunk in out for _, fr in chunk]
    assert got == [frames[0], frames[2]]  # the corrupt one is skipped, the tail waits for its rest
    assert f.rejected["bad RTCM3 CRC"] >= 1 and f.rejected["bytes outside RTCM3 messages"] >= 5
    assert [n for n, _ in f.feed(frames[3][5:])] == [4094]


@pytest.mark.parametrize("version", [2, 1])
def test_corrections_reach_the_receiver_exactly_and_gga_goes_back(tmp_path, fixes, version):
    frames = synthetic_rtcm(40, seed=3)
    db = load_output_dbc()
    with LocalCaster(frames, mount="RTKDR", user="car", password="pw", period_s=0.05, loop=False) as caster, \
            PtyReceiver(tmp_path) as rx, VirtualCan() as vcan, collect_can_outputs(vcan.out_channel) as can_out:
        port = PortReader(rx.master)
        cfg = LiveConfig(gnss_url=f"serial://{rx.link}", ntrip_url=f"ntrip://car:pw@{caster.url_host}/RTKDR?version={version}",
                         gga_every_s=0.2, heartbeat_s=0.05, can_out=f"virtual:{vcan.out_channel}", nmea_out="tcp://127.0.0.1:0",
                         silence_timeout_s=2.0, corrections_max_age_s=5.0)
        loop = LiveLoop(cfg)
        try:
            with loop:
                _until(lambda: loop.status().gnss.connects == 1, "the receiver port")
                import socket as _s

                nmea = _s.create_connection(("127.0.0.1", loop.nmea.port), timeout=5)
                for g in fixes[:20]:  # a receiver delivering fixes: the heartbeats carry them (no CAN here)
                    rx.write(fix_sentences(g))
                    time.sleep(0.05)
                _until(lambda: caster.sent_frames == len(frames), "the caster to send every frame")
                _until(lambda: len(port.data) >= len(caster.sent_bytes), "the bytes at the receiver")
                _until(lambda: len(caster.gga) >= 2, "GGA uploads")
                st = loop.status()
                nmea_bytes = nmea.recv(65536)
                nmea.close()
                final = loop.stop()
        finally:
            port.close()
        msgs = can_out.messages()
        assert bytes(port.data) == bytes(caster.sent_bytes)  # exactly the caster's bytes, nothing else
        assert len(caster.requests) == 1 and caster.table_requests == 1 and not caster.refused  # the source table first
        if version == 2:
            assert b"Ntrip-Version: Ntrip/2.0" in caster.requests[0]
    c = st.corrections
    assert c.state == SourceState.CONNECTED and c.connects == 1 and c.age_s < 2.0
    assert c.messages == {1005: 20, 1006: 20, 4094: 40} and c.bytes_forwarded == len(caster.sent_bytes)
    assert "rtcm connected 80 msgs age 0" in st.summary() and " s from RTKDR" in st.summary()  # the mount point named
    assert final.corrections.gga_sent >= 2
    # the GGA uploaded is the session's position (the last fix, gnss-only)
    gga = NMEAReader.parse(caster.gga[-1])
    assert gga.msgID == "GGA" and abs(gga.lat - fixes[19].lat_deg) < 1e-6 and abs(gga.lon - fixes[19].lon_deg) < 1e-6
    # the NMEA output's GGA carries the age of the corrections
    out_gga = [NMEAReader.parse(ln + b"\r\n") for ln in nmea_bytes.split(b"\r\n") if ln.startswith(b"$GNGGA")]
    assert out_gga and all(g.diffAge != "" and 0 <= float(g.diffAge) < 5 for g in out_gga[-3:])
    gnss_frames = [db.decode_message(GNSS_ID, m.data) for m in msgs if m.arbitration_id == GNSS_ID]
    status_frames = [db.decode_message(STATUS_ID, m.data, decode_choices=False) for m in msgs if m.arbitration_id == STATUS_ID]
    assert gnss_frames and gnss_frames[-1]["CORR_AGE"] < 2.0
    assert status_frames[-1]["CORRECTIONS"] == 1  # fresh


def test_caster_drop_reconnects_and_bad_credentials_are_said(tmp_path):
    frames = synthetic_rtcm(400, seed=5)
    with LocalCaster(frames, mount="M", user="u", password="p", period_s=0.02) as caster, PtyReceiver(tmp_path) as rx:
        port = PortReader(rx.master)
        cfg = LiveConfig(gnss_url=f"serial://{rx.link}", ntrip_url=f"ntrip://u:p@{caster.url_host}/M", heartbeat_s=0,
                         reconnect_min_s=0.05, reconnect_max_s=0.2, corrections_max_age_s=0.5, gga_every_s=0)
        bad_pw = LiveLoop(LiveConfig(gnss_url=f"serial://{rx.link}", ntrip_url=f"ntrip://u:wrong@{caster.url_host}/M",
                                     heartbeat_s=0, reconnect_min_s=0.05, reconnect_max_s=0.2))
        loop = LiveLoop(cfg)
        try:
            with loop:
                _until(lambda: loop.status().corrections.messages.get(1005, 0) > 5, "corrections")
                caster.drop_clients()  # a caster restart
                _until(lambda: loop.status().corrections.connects == 2, "the reconnect")
                n = sum(loop.status().corrections.messages.values())
                _until(lambda: sum(loop.status().corrections.messages.values()) > n + 5, "corrections again")
                assert loop.status().corrections.disconnects == 1
                caster.pause()  # the caster goes quiet: stale, then the client reconnects by itself
                _until(lambda: "rtcm-stale" in loop.status().faults or "rtcm-reconnecting" in loop.status().faults, "stale")
                caster.pause(False)
                _until(lambda: not [f for f in loop.status().faults if f.startswith("rtcm")], "fresh again")
            with bad_pw:
                _until(lambda: "401" in bad_pw.status().corrections.last_error, "the refusal")
                st = bad_pw.status()
            assert st.corrections.state == SourceState.RECONNECTING and "rtcm-reconnecting" in st.faults
            assert "u:wrong" not in st.summary() and "wrong" not in st.corrections.url
        finally:
            port.close()
        assert "bad credentials" in caster.refused

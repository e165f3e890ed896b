"""Never silent: heartbeats while CAN is quiet, degraded GNSS on garbage, errors said once, late fixes normal.

GNSS on a pty (the comma2k19 fixes as a receiver would send them), CAN on a
python-can virtual bus; the loop clock is a ManualClock the test advances, so
heartbeat counts are exact. The CLI tests run ``rtkdr live`` on devices that
do not exist, bounded by --duration-s.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from test_live_common import DATA, PtyReceiver, VirtualCan, can_map_for, collect_can_outputs

from rtkdr.io.drive import load_drive
from rtkdr.live import LiveConfig, LiveLoop
from rtkdr.live.clock import ManualClock
from rtkdr.live.feed import fix_sentences
from rtkdr.live.outputs import GNSS_ID, MOTION_ID, POSITION_ID, STATUS_ID, load_output_dbc
from rtkdr.live.status import STATE_CODES, SourceState

WAIT_S = 10.0
RTKDR = [sys.executable, "-m", "rtkdr.cli.main"]


@pytest.fixture(scope="module")
def fixes():
    return load_drive(DATA).gnss[:40]


def _wait(loop: LiveLoop, pred, what: str) -> None:
    assert loop.wait_until(pred, WAIT_S), f"timed out waiting for {what}: {loop.status()}"


def test_can_silent_gives_gnss_only_heartbeats_at_a_fixed_rate(tmp_path, fixes):
    clock = ManualClock()
    db = load_output_dbc()
    with PtyReceiver(tmp_path) as rx, VirtualCan() as vcan, collect_can_outputs(vcan.out_channel) as out:
        cfg = LiveConfig(gnss_url=f"serial://{rx.link}", can_url=f"virtual:{vcan.channel}", can_map=can_map_for(DATA),
                         can_out=f"virtual:{vcan.out_channel}", silence_timeout_s=0.5, heartbeat_s=0.1)
        loop = LiveLoop(cfg, clock=clock)
        with loop:
            _wait(loop, lambda lp: lp.status().gnss.connects == 1 and lp.status().can.connects == 1, "connect")
            for k in range(10):
                rx.write(fix_sentences(fixes[k]))
                _wait(loop, lambda lp, n=k + 1: lp.status().gnss.items >= n, f"fix {k + 1}")
                before = loop.heartbeats
                clock.advance(0.1)  # no CAN frame at all: every 0.1 s of the loop clock is one heartbeat
                _wait(loop, lambda lp, b=before: lp.heartbeats == b + 1, f"heartbeat {k + 1}")
            st = loop.stop()
        msgs = out.messages()
    assert st.heartbeats == 10 and st.steps == 0
    assert "can-silent" in st.faults and st.can.state == SourceState.SILENT
    by_id: dict[int, list] = {}
    for m in msgs:
        by_id.setdefault(m.arbitration_id, []).append(db.decode_message(m.arbitration_id, m.data, decode_choices=False))
    assert {len(v) for v in by_id.values()} == {10} and set(by_id) == {POSITION_ID, MOTION_ID, STATUS_ID, GNSS_ID}
    # the last heartbeat: the position is the last fix as it came (mode gnss-only), CAN_STATE says silent
    last = fixes[9]
    assert by_id[POSITION_ID][-1]["POSITION_VALID"] == 1
    assert abs(by_id[POSITION_ID][-1]["LATITUDE"] - last.lat_deg) < 1e-7
    assert abs(by_id[POSITION_ID][-1]["LONGITUDE"] - last.lon_deg) < 1e-7
    assert by_id[MOTION_ID][-1]["MODE"] == 4
    assert by_id[STATUS_ID][-1]["CAN_STATE"] == STATE_CODES[SourceState.SILENT]
    assert by_id[STATUS_ID][-1]["GNSS_STATE"] == STATE_CODES[SourceState.CONNECTED]
    counters = [d["COUNTER"] for d in by_id[MOTION_ID]]
    assert counters == [k % 16 for k in range(counters[0], counters[0] + 10)]


def test_garbage_on_the_receiver_line_is_degraded_then_recovers(tmp_path, fixes):
    clock = ManualClock()
    with PtyReceiver(tmp_path) as rx:
        loop = LiveLoop(LiveConfig(gnss_url=f"serial://{rx.link}", silence_timeout_s=5.0, heartbeat_s=0), clock=clock)
        with loop:
            _wait(loop, lambda lp: lp.status().gnss.connects == 1, "connect")
            rx.write(fix_sentences(fixes[0]))
            _wait(loop, lambda lp: lp.status().gnss.items == 1 and lp.status().gnss.state == SourceState.CONNECTED, "a fix")
            good = fix_sentences(fixes[1]).split(b"\r\n")[0]
            bad = good[:-2] + (b"00" if good[-2:] != b"00" else b"11")  # wrong checksum
            for _ in range(5):
                rx.write(bad + b"\r\n")
            rx.write(b"\x00\xff\x13garbage at the wrong baud rate\r\n")
            _wait(loop, lambda lp: lp.status().gnss.state == SourceState.DEGRADED
                  and lp.status().gnss.rejected.get("bad checksum", 0) == 5 and lp.status().gnss.rejected.get("non-NMEA line"), "degraded")
            st = loop.status()
            assert "gnss-degraded" in st.faults
            assert st.gnss.rejected["bad checksum"] == 5
            line = st.summary()
            assert "gnss degraded" in line and "rejected" in line and "bad checksum 5" in line, line
            clock.advance(2.5)  # longer than the degraded hold, with good fixes again
            for g in fixes[2:5]:
                rx.write(fix_sentences(g))
            _wait(loop, lambda lp: lp.status().gnss.items >= 4 and lp.status().gnss.state == SourceState.CONNECTED, "recovery")
            st = loop.stop()
    assert "gnss-degraded" not in st.faults


def test_missing_device_is_said_once_then_retried():
    dev = "/dev/rtkdr-no-such-receiver"
    r = subprocess.run(RTKDR + ["live", "--gnss", f"serial://{dev}", "--can-out", "socketcan:rtkdrnope0",
                                "--duration-s", "3", "-q"], capture_output=True, timeout=60)
    err = r.stderr.decode()
    assert r.returncode == 0, err
    assert "Traceback" not in err
    said = [ln for ln in err.splitlines() if dev in ln]
    assert len(said) == 1, err  # once, although it was retried every <= 2 s
    assert "No such file or directory" in said[0] and "retrying" in said[0]
    can_out = [ln for ln in err.splitlines() if "rtkdrnope0" in ln]
    assert len(can_out) == 1, err  # --can-out not up (boot): said once, retried, not fatal
    assert b"reconnecting" in r.stdout  # the final status: still trying

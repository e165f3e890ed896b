"""The host clock off the receiver's UTC (issue 28 row "host clock 1 s off"): measured, corrected with a message, or
the outputs marked untrusted on every output -- never "ok".

The bundled drive through a pty receiver (the receiver's UTC) and a virtual bus whose frames carry the host clock:
the bus stamps are shifted by the host clock's error, as SocketCAN stamps frames with a host clock that is off.
"""

from __future__ import annotations

import math

import pytest

from test_live_common import DATA, NmeaClient, PtyReceiver, VirtualCan, can_map_for, collect_can_outputs

from rtkdr.io.drive import load_drive
from rtkdr.io.track import write_track_csv
from rtkdr.replay import params_for_drive, run_drive
from rtkdr.live import LiveConfig, LiveLoop
from rtkdr.live.clock import HostClockCheck, HostClockState, ManualClock
from rtkdr.live.feed import LockstepFeeder, RawFrame, candump_frames, frame_ranks, time_ordered
from rtkdr.live.outputs import GNSS_ID, load_output_dbc
from rtkdr.live.trust import FAULT_BITS, HOST_CLOCK_OFF

pynmeagps = pytest.importorskip("pynmeagps")
SECONDS = 6.0


@pytest.fixture(scope="module")
def inputs():
    d = load_drive(DATA)
    frames = [f for f in candump_frames(DATA / "can.log", channel="can0") if f.frame_id in (0x24, 0xAA)]
    t0 = d.gnss[0].t_s
    return [g for g in d.gnss if g.t_s < t0 + SECONDS], [f for f in frames if f.t_s < t0 + SECONDS]


def _session(tmp_path, inputs, host_off_s: float, **kw):
    fixes, frames = inputs
    outs = []
    with PtyReceiver(tmp_path) as rx, VirtualCan() as vcan, collect_can_outputs(vcan.out_channel) as can_out:
        cfg = LiveConfig(gnss_url=f"serial://{rx.link}", can_url=f"virtual:{vcan.channel}", can_map=can_map_for(DATA),
                         can_out=f"virtual:{vcan.out_channel}", nmea_out="tcp://127.0.0.1:0", record_dir=tmp_path / "rec", **kw)
        loop = LiveLoop(cfg, clock=ManualClock(), on_output=lambda s, o: outs.append((s, o)))
        with loop:
            assert loop.wait_until(lambda lp: lp.status().gnss.connects == 1 and lp.status().can.connects == 1, 10)
            with NmeaClient(loop.nmea.port) as nmea:
                assert loop.wait_until(lambda lp: lp.nmea.n_clients == 1, 5)
                shifted = lambda f: vcan.send(RawFrame(f.t_s + host_off_s, f.channel, f.frame_id, f.is_extended, f.data))  # noqa: E731
                LockstepFeeder(loop, rx.write, shifted).feed(time_ordered(fixes, frames, frame_ranks(loop.decoder)))
                st = loop.stop()
            nmea_bytes = nmea.data
        msgs = can_out.messages()
    assert st.error == ""
    return loop, st, outs, msgs, nmea_bytes


def _errors_m(ref, outs, host_off_s: float) -> list[float]:
    by_t = {round(s.t_s, 6): s for s, _ in ref}
    out = []
    for s, _ in outs:
        r = by_t.get(round(s.t_s - host_off_s, 6))
        if r is not None and math.isfinite(s.east_m) and math.isfinite(r.east_m):
            out.append(math.hypot(s.east_m - r.east_m, s.north_m - r.north_m))
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory, inputs):
    return _session(tmp_path_factory.mktemp("ref"), inputs, 0.0)


def test_host_clock_on_time_is_ok(reference):
    loop, st, outs, msgs, _ = reference
    assert st.host_clock == "ok" and abs(st.host_clock_lag_s) < 0.05 and st.host_clock_correction_s == 0.0
    assert HOST_CLOCK_OFF not in st.faults and not loop.messages and st.untrusted_outputs == 0
    db = load_output_dbc()
    gns = [db.decode_message(m.arbitration_id, m.data, decode_choices=False) for m in msgs if m.arbitration_id == GNSS_ID]
    assert gns[-1]["HOST_CLOCK"] == 1 and gns[-1]["OUTPUT_TRUSTED"] == 1


@pytest.mark.parametrize("host_off_s", [1.0, -1.0])
def test_host_clock_off_is_corrected_and_said(tmp_path, inputs, reference, host_off_s):
    loop, st, outs, msgs, _ = _session(tmp_path, inputs, host_off_s)
    assert st.host_clock == "corrected" and abs(st.host_clock_correction_s - host_off_s) < 0.02
    said = list(loop.messages)
    assert len(said) == 1 and said[0].startswith("host clock ") and "moved onto the bus clock" in said[0]
    assert abs(float(said[0].split()[2]) - host_off_s) < 0.02
    assert "host clock" in st.summary() and "corrected by" in st.summary()
    readme = (tmp_path / "rec" / "README.md").read_text()
    assert "the fix times in gnss.csv are moved onto the bus clock by" in readme
    # the record holds the moved times: rtkdr run on it is the live track, row for row
    rec = load_drive(tmp_path / "rec")
    write_track_csv(run_drive(rec, params_for_drive(rec)).track, tmp_path / "replay.csv")
    rows = lambda p: [ln for ln in p.read_text().splitlines() if not ln.startswith("#")]  # noqa: E731
    assert rows(tmp_path / "rec" / "track.csv") == rows(tmp_path / "replay.csv")
    err = _errors_m(reference[2], outs, host_off_s)
    # before: 29 m median (the fixes placed a second away along the track); corrected: the on-time track within cm
    assert len(err) > 250 and sorted(err)[len(err) // 2] < 0.1 and max(err) < 0.3


def test_host_clock_off_not_corrected_is_untrusted_on_every_output(tmp_path, inputs, reference):
    loop, st, outs, msgs, nmea_bytes = _session(tmp_path, inputs, 1.0, host_clock_correct=False)
    assert st.host_clock == "off" and HOST_CLOCK_OFF in st.faults and not st.summary().endswith("| ok")
    late = [(s, o) for s, o in outs if s.t_s - 1.0 > inputs[0][8].t_s]  # after the verdict (4 fixes)
    assert late and all(not o.trusted and HOST_CLOCK_OFF in o.faults for _, o in late)
    moving = [(s, o) for s, o in late if s.mode != "init" and s.speed_mps > 5.0]
    # the error estimate grows by v x the offset: the position is that far along the track from the truth
    assert moving and all(o.h_std_m >= abs(s.speed_mps) * 0.99 for s, o in moving)
    # CAN: OUTPUT_TRUSTED 0, the host-clock bit, HOST_CLOCK off
    db = load_output_dbc()
    gns = [db.decode_message(m.arbitration_id, m.data, decode_choices=False) for m in msgs if m.arbitration_id == GNSS_ID]
    assert gns[-1]["OUTPUT_TRUSTED"] == 0 and gns[-1]["HOST_CLOCK"] == 3
    assert gns[-1]["FAULTS"] >> FAULT_BITS[HOST_CLOCK_OFF] & 1
    # NMEA: quality 6 (estimated), never the fix's quality 1
    ggas = [m for m in _parse(nmea_bytes) if m.msgID == "GGA"]
    assert ggas and ggas[-1].quality == 6
    on_time = [m for m in _parse(reference[4]) if m.msgID == "GGA"]
    assert on_time[-1].quality == 1


def _parse(data: bytes):
    import io

    rd = pynmeagps.NMEAReader(io.BytesIO(data))
    return [msg for _raw, msg in rd]


def test_host_clock_check_is_robust_to_late_epochs_and_jitter():
    chk = HostClockCheck(tolerance_s=0.25)
    lags = [0.05, 0.06, 0.9, 0.05, 0.07, 0.04, 1.2, 0.05]  # a receiver 50 ms late, two epochs stuck in a buffer
    for k, lag in enumerate(lags):
        v = chk.observe(100.0 + k * 0.1, 100.0 + k * 0.1 + lag)
    assert v.state == HostClockState.OK and abs(v.lag_s - 0.05) < 0.02 and v.correction_s == 0.0
    for k in range(8, 16):  # NTP steps the host clock 2 s back mid-drive
        v = chk.observe(100.0 + k * 0.1, 100.0 + k * 0.1 - 2.0 + 0.05)
    assert v.state == HostClockState.CORRECTED and abs(v.correction_s + 1.95) < 0.02 and "off" in v.message


def test_fixes_are_held_once_at_most_without_a_bus():
    """CAN configured but silent from the start: the first fixes wait for it once (a few), then go on one by one."""
    from rtkdr.core.types import GnssFix
    from rtkdr.live.clock import HOST_CLOCK_HOLD_FIXES

    loop = LiveLoop(LiveConfig(can_url="virtual:rtkdr-test-never", can_map=can_map_for(DATA)), clock=ManualClock())
    fed = []
    loop._feed_gnss = fed.append  # what reaches the engine, in order
    for k in range(30):
        loop._gnss(GnssFix(1000.0 + 0.1 * k, 37.7, -122.4))
    # all of them in order: the first HOST_CLOCK_HOLD_FIXES waited once (before: held again in batches of 8, 3 left)
    assert [g.t_s for g in fed] == [1000.0 + 0.1 * k for k in range(30)] and HOST_CLOCK_HOLD_FIXES < 30
    assert loop._last_fix.t_s == 1000.0 + 0.1 * 29

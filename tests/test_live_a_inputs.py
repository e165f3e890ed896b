"""Inputs a real car gives (issue 28, rows "every CAN frame duplicated", "receiver unplugged and replugged", "CAN silent
for 5 s"): a pty receiver and a virtual bus carrying the bundled drive, fed by the lockstep feeder."""

from __future__ import annotations

import math

import pytest

from test_live_common import (PtyReceiver, VirtualCan, drive_inputs, drive_window, live_config,
                              wait_for)

from rtkdr.live import LiveLoop
from rtkdr.live.clock import ManualClock
from rtkdr.live.feed import LockstepFeeder, RawFrame, frame_ranks, time_ordered
from rtkdr.live.loop import GAP_DROP

GEOID_SEP_M = -32.1  # San Francisco: the ellipsoid is 32 m below mean sea level


@pytest.fixture(scope="module")
def inputs():
    return drive_inputs()


def _with_geoid(sentences: bytes, height_m: float) -> bytes:
    """The receiver's GGA as a real one sends it: altitude above MSL and the geoid separation (here 0 in feed's)."""
    from rtkdr.live.outputs import _sentence

    out = []
    for line in sentences.split(b"\r\n"):
        if line.startswith(b"$GNGGA"):
            f = line[1:line.index(b"*")].decode().split(",")
            f[9], f[11] = f"{height_m - GEOID_SEP_M:.3f}", f"{GEOID_SEP_M:.3f}"
            out.append(_sentence(",".join(f)).rstrip(b"\r\n"))
        elif line:
            out.append(line)
    return b"\r\n".join(out) + b"\r\n"


def test_no_altitude_glitch_after_the_receiver_is_replugged(tmp_path, inputs):
    t0 = inputs[0][0].t_s
    alts = []
    with PtyReceiver(tmp_path) as rx, VirtualCan() as vcan:
        loop = LiveLoop(live_config(gnss_url=f"serial://{rx.link}", can_url=f"virtual:{vcan.channel}"), clock=ManualClock(),
                        on_output=lambda s, o: alts.append(o.altitude_msl_m))
        with loop:
            wait_for(loop, lambda lp: lp.status().gnss.connects == 1 and lp.status().can.connects == 1, "connect")
            height = {round(g.t_s, 3): g.height_m for g in inputs[0]}
            feeder = LockstepFeeder(loop, lambda data: rx.write(_with_geoid(data, _height_of(data, height))), vcan.send)
            fixes, frames = drive_window(inputs, t0, t0 + 3.0)
            feeder.feed(time_ordered(fixes, frames, frame_ranks(loop.decoder)))
            rx.unplug()
            wait_for(loop, lambda lp: "gnss-reconnecting" in lp.status().faults, "gnss-reconnecting")
            rx.plug()
            wait_for(loop, lambda lp: lp.status().gnss.connects == 2, "reconnect")
            feeder.write_gnss = lambda data: rx.write(_with_geoid(data, _height_of(data, height)))
            feeder.fixes_sent = loop.status().gnss.items
            # frames first (the car drives on while the new connection has not sent a GGA yet), then fixes
            feeder.feed(time_ordered(*drive_window(inputs, t0 + 3.05, t0 + 5.0), frame_ranks(loop.decoder)))
            st = loop.stop()
    assert st.gnss.connects == 2 and st.error == ""
    msl = [a for a in alts if math.isfinite(a)]
    assert len(msl) > 300
    true_msl = [h - GEOID_SEP_M for h in height.values()]
    assert min(true_msl) - 1.0 < min(msl) and max(msl) < max(true_msl) + 1.0  # never the ellipsoidal height (32 m off)
    assert max(abs(b - a) for a, b in zip(msl, msl[1:])) < 1.0


def _height_of(data: bytes, height: dict[float, float]) -> float:
    """The fix's height, looked up by the GGA's time of day."""
    line = next(ln for ln in data.split(b"\r\n") if ln.startswith(b"$GNGGA"))
    hms = line.split(b",")[1].decode()
    tod = int(hms[:2]) * 3600 + int(hms[2:4]) * 60 + float(hms[4:])
    return next(h for t, h in height.items() if abs(t % 86400.0 - tod) < 5e-4)


def _run(inputs, t0: float, t1: float, send_twice: bool = False, drop_can: tuple[float, float] | None = None, **kw):
    """The window fed through a pty and a virtual bus; (loop, status, steps, outputs)."""
    import tempfile
    from pathlib import Path

    fixes, frames = drive_window(inputs, t0, t1)
    if drop_can is not None:  # the bus silent over [a, b) (the fixes go on)
        frames = [f for f in frames if not drop_can[0] <= f.t_s < drop_can[1]]
    steps, outs = [], []
    with tempfile.TemporaryDirectory() as tmp, PtyReceiver(Path(tmp)) as rx, VirtualCan() as vcan:
        loop = LiveLoop(live_config(gnss_url=f"serial://{rx.link}", can_url=f"virtual:{vcan.channel}", **kw), clock=ManualClock(),
                        on_output=lambda s, o: (steps.append(s), outs.append(o)))
        with loop:
            wait_for(loop, lambda lp: lp.status().gnss.connects == 1 and lp.status().can.connects == 1, "connect")

            def send(f: RawFrame) -> None:
                vcan.send(f)
                if send_twice:  # a bridged bus: the same frame again, 0.3 ms later
                    vcan.send(RawFrame(f.t_s + 0.0003, f.channel, f.frame_id, f.is_extended, f.data))
                    feeder.frames_sent += 1

            feeder = LockstepFeeder(loop, rx.write, send)
            feeder.feed(time_ordered(fixes, frames, frame_ranks(loop.decoder)))
            st = loop.stop()
    assert st.error == ""
    return loop, st, steps, outs


def test_every_can_frame_duplicated_is_dropped_and_counted(inputs):
    t0 = inputs[0][0].t_s
    _, ref, ref_steps, _ = _run(inputs, t0, t0 + 4.0)
    _, st, steps, _ = _run(inputs, t0, t0 + 4.0, send_twice=True)
    n_frames = len(drive_window(inputs, t0, t0 + 4.0)[1])
    # the first copies go through until they are the pattern (16 frames): an adapter that hands over two real
    # frames of an unchanged signal at once now and then keeps both
    passed = st.can.items - n_frames
    assert 0 <= passed <= 4 and st.duplicates == n_frames - passed and ref.duplicates == 0
    assert "duplicate CAN frames dropped" in st.summary()
    # one output per wheel sample, as without the copies (before: one per copy too, twice as many)
    assert len(ref_steps) > 300 and len(steps) - len(ref_steps) <= passed
    assert abs(steps[-1].east_m - ref_steps[-1].east_m) < 1e-3 and abs(steps[-1].north_m - ref_steps[-1].north_m) < 1e-3


def test_an_occasional_repeated_frame_is_kept(inputs):
    """Two real frames of an unchanged signal handed over together (a USB adapter's batch) are not copies."""
    from rtkdr.live.clock import RealClock
    from rtkdr.live.sources import CanSource, SourceTiming

    src = CanSource("virtual:x", lambda *a: None, RealClock(), SourceTiming(0.01, 0.05, 0.03), frozenset({0xAA}))
    data = bytes(8)
    kept = [not src._duplicate(0xAA, 0.01 * k + (0.0095 if k == 50 else 0.0), data) for k in range(100)]
    assert all(kept) and src.duplicates == 0  # frame 50 came 0.5 ms after 49 with the same data: kept
    src = CanSource("virtual:x", lambda *a: None, RealClock(), SourceTiming(0.01, 0.05, 0.03), frozenset({0x24}))
    bridged = [not src._duplicate(0x24, 0.01 * (k // 2) + 0.0003 * (k % 2), data) for k in range(100)]
    assert sum(bridged) <= 50 + 4 and src.duplicates >= 46 and all(bridged[k] for k in range(0, 100, 2))


def test_output_rate_cap(inputs):
    """Wheel samples at 1 kHz (4 wheel ids mapped separately, a misconfigured map...): published at most 200/s."""
    from test_live_common import collect_can_outputs

    from rtkdr.core.types import WheelSpeeds
    from rtkdr.live.outputs import POSITION_ID

    with VirtualCan() as vcan, collect_can_outputs(vcan.out_channel) as out:
        loop = LiveLoop(live_config(can_out=f"virtual:{vcan.out_channel}", max_output_hz=200.0), clock=ManualClock())
        with loop:
            t0 = inputs[0][0].t_s
            for k in range(1000):  # 1 s of sample time
                loop.queue.put(("sample", 0.0, WheelSpeeds(t0 + 0.001 * k, 10.0, 10.0, 10.0, 10.0)))
            wait_for(loop, lambda lp: lp.steps == 1000 and len(lp.queue) == 0 and not lp.busy, "the samples")
            st = loop.stop()
        published = [m for m in out.messages() if m.arbitration_id == POSITION_ID]
    assert st.steps == 1000 and st.outputs_capped == 1000 - len(published)
    assert 200 <= len(published) <= 200 + 10 + 1  # the rate x 1 s plus the burst


def _queued_run(inputs, t0: float, t1: float, drop_can: tuple[float, float] | None = None):
    """The window put straight into the loop's queue in time order (the sources bypassed: fast); the steps."""
    import threading

    from rtkdr.live.sources import CanFrame

    fixes, frames = drive_window(inputs, t0, t1)
    if drop_can is not None:  # the bus silent over [a, b) (the fixes go on)
        frames = [f for f in frames if not drop_can[0] <= f.t_s < drop_can[1]]
    steps, outs = [], []
    # can_url makes the loop treat the queue's frames as a live bus (the sources themselves are not started)
    loop = LiveLoop(live_config(), clock=ManualClock(), on_output=lambda s, o: (steps.append(s), outs.append(o)))
    loop._live_bus = True
    loop.gap_guard.gap_s = loop.cfg.can_gap_s
    never = threading.Event()
    with loop:
        for kind, _t, item in time_ordered(fixes, frames, frame_ranks(loop.decoder)):
            if kind == "gnss":
                loop.queue.put_wait(("gnss", 0.0, item), never)
            else:
                loop.queue.put_wait(("frame", 0.0, CanFrame(item.t_s, item.frame_id, item.is_extended, item.data)), never)
        wait_for(loop, lambda lp: len(lp.queue) == 0 and not lp.busy, "the queue")
        st = loop.stop()
    assert st.error == ""
    return st, steps, outs


def test_can_silent_5_s_does_not_damage_the_track(inputs):
    """The bus silent 5 s at 30 s while the fixes go on (issue row "CAN silent for 5 s, then back")."""
    t0 = inputs[0][0].t_s
    _, ref, _ = _queued_run(inputs, t0, t0 + 50.0)
    st, steps, outs = _queued_run(inputs, t0, t0 + 50.0, drop_can=(t0 + 30.0, t0 + 35.0))
    by_t = {s.t_s: s for s in ref}
    late = [math.hypot(s.east_m - by_t[s.t_s].east_m, s.north_m - by_t[s.t_s].north_m)
            for s in steps if s.t_s >= t0 + 43.0 and s.t_s in by_t]
    assert len(late) > 500
    # before: 1.50 m mean over 43-50 s (the fixes of the silence placed along one 5-s wheel step); now 0.11 m
    assert sum(late) / len(late) < 0.3, sum(late) / len(late)
    assert 45 <= st.drops[GAP_DROP] <= 51  # the fixes stamped inside the silence (10 Hz x 5 s)
    # the outputs right after the resume (dead reckoning across the gap) say so: untrusted, the time jump flagged
    resumed = [o for o in outs if t0 + 35.0 <= o.t_s < t0 + 35.5]
    assert resumed and all(not o.trusted for o in resumed) and any("time-jump" in o.faults for o in resumed)
    assert all(o.trusted for o in outs if t0 + 20.0 <= o.t_s < t0 + 30.0 and o.mode != "init")

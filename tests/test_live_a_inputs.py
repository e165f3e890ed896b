"""Inputs a real car gives (issue 28, rows "every CAN frame duplicated", "receiver unplugged and replugged", "CAN silent
for 5 s"): a pty receiver and a virtual bus carrying the bundled drive, fed by the lockstep feeder."""

from __future__ import annotations

import math

import pytest

from test_live_common import DATA, PtyReceiver, VirtualCan, can_map_for

from rtkdr.io.drive import load_drive
from rtkdr.live import LiveConfig, LiveLoop
from rtkdr.live.clock import ManualClock
from rtkdr.live.feed import LockstepFeeder, RawFrame, candump_frames, fix_sentences, frame_ranks, time_ordered
from rtkdr.live.loop import GAP_DROP

WAIT_S = 10.0
GEOID_SEP_M = -32.1  # San Francisco: the ellipsoid is 32 m below mean sea level


@pytest.fixture(scope="module")
def inputs():
    d = load_drive(DATA)
    frames = [f for f in candump_frames(DATA / "can.log", channel="can0") if f.frame_id in (0x24, 0xAA)]
    return d.gnss, frames


def _window(inputs, t0: float, t1: float):
    fixes, frames = inputs
    return [g for g in fixes if t0 <= g.t_s < t1], [f for f in frames if t0 <= f.t_s < t1]


def _config(**kw) -> LiveConfig:
    base = dict(can_map=can_map_for(DATA), reconnect_min_s=0.01, reconnect_max_s=0.05, silence_timeout_s=0.5)
    base.update(kw)
    return LiveConfig(**base)


def _wait(loop: LiveLoop, pred, what: str) -> None:
    assert loop.wait_until(pred, WAIT_S), f"timed out waiting for {what}: {loop.status()}"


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
        loop = LiveLoop(_config(gnss_url=f"serial://{rx.link}", can_url=f"virtual:{vcan.channel}"), clock=ManualClock(),
                        on_output=lambda s, o: alts.append(o.altitude_msl_m))
        with loop:
            _wait(loop, lambda lp: lp.status().gnss.connects == 1 and lp.status().can.connects == 1, "connect")
            height = {round(g.t_s, 3): g.height_m for g in inputs[0]}
            feeder = LockstepFeeder(loop, lambda data: rx.write(_with_geoid(data, _height_of(data, height))), vcan.send)
            fixes, frames = _window(inputs, t0, t0 + 3.0)
            feeder.feed(time_ordered(fixes, frames, frame_ranks(loop.decoder)))
            rx.unplug()
            _wait(loop, lambda lp: "gnss-reconnecting" in lp.status().faults, "gnss-reconnecting")
            rx.plug()
            _wait(loop, lambda lp: lp.status().gnss.connects == 2, "reconnect")
            feeder.write_gnss = lambda data: rx.write(_with_geoid(data, _height_of(data, height)))
            feeder.fixes_sent = loop.status().gnss.items
            # frames first (the car drives on while the new connection has not sent a GGA yet), then fixes
            feeder.feed(time_ordered(*_window(inputs, t0 + 3.05, t0 + 5.0), frame_ranks(loop.decoder)))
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

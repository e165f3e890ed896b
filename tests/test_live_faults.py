"""Faults on the live inputs: the loop keeps running, the status names the fault, and it recovers by itself.

Each test feeds a few seconds of the real comma2k19 drive (GNSS on a pty or
TCP, CAN on a virtual bus) with the lockstep feeder, injects the fault, checks
``LiveStatus``, removes the fault and checks that outputs resume. Time for
the silence/flood rules is a ManualClock the test advances; every wait is
bounded.
"""

from __future__ import annotations

import socket
import threading
from collections import Counter

import pytest

from test_live_common import (WAIT_S, PtyReceiver, VirtualCan, drive_inputs, drive_window, live_config,
                              wait_for)

from rtkdr.core.types import GnssFix, WheelSpeeds
from rtkdr.live import LiveLoop
from rtkdr.live.clock import ManualClock
from rtkdr.live.feed import LockstepFeeder, fix_sentences, frame_ranks, time_ordered
from rtkdr.live.loop import InputQueue
from rtkdr.live.sources import SourceState



@pytest.fixture(scope="module")
def inputs():
    return drive_inputs()


def test_serial_unplugged_and_plugged_back(tmp_path, inputs):
    t_start = inputs[0][0].t_s
    with PtyReceiver(tmp_path) as rx, VirtualCan() as vcan:
        loop = LiveLoop(live_config(gnss_url=f"serial://{rx.link}", can_url=f"virtual:{vcan.channel}"), clock=ManualClock())
        with loop:
            wait_for(loop, lambda lp: lp.status().gnss.connects == 1 and lp.status().can.connects == 1, "connect")
            feeder = LockstepFeeder(loop, rx.write, vcan.send)
            first = drive_window(inputs, t_start, t_start + 5.0)
            feeder.feed(time_ordered(*first, frame_ranks(loop.decoder)))
            fixes_before, steps_before = loop.status().gnss.items, loop.steps
            assert fixes_before == len(first[0]) > 40 and steps_before > 300

            rx.unplug()  # the receiver's USB cable pulled: the port's fd fails, the path disappears
            wait_for(loop, lambda lp: "gnss-reconnecting" in lp.status().faults, "gnss-reconnecting")
            st = loop.status()
            assert st.gnss.state == SourceState.RECONNECTING and st.gnss.disconnects == 1 and st.running
            # the car keeps driving meanwhile: dead reckoning on CAN only
            for f in drive_window(inputs, t_start + 5.0, t_start + 6.0)[1]:
                vcan.send(f)
                feeder.frames_sent += 1
            feeder.drain()
            assert loop.steps > steps_before

            rx.plug()  # back: a new pty behind the same symlink
            wait_for(loop, lambda lp: lp.status().gnss.connects == 2 and lp.status().gnss.state == SourceState.CONNECTED, "reconnect")
            feeder.write_gnss = rx.write
            feeder.fixes_sent = loop.status().gnss.items
            steps_mid = loop.steps
            second = drive_window(inputs, t_start + 6.0, t_start + 9.0)
            feeder.feed(time_ordered(*second, frame_ranks(loop.decoder)))
            st = loop.stop()
    assert st.gnss.items == fixes_before + len(second[0]) > fixes_before + 20
    assert loop.steps > steps_mid + 200
    assert st.error == "" and "gnss-reconnecting" not in st.faults


def test_tcp_stream_drops_and_comes_back(inputs):
    fixes = drive_window(inputs, inputs[0][0].t_s, inputs[0][0].t_s + 3.0)[0]
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    server.settimeout(WAIT_S)
    loop = LiveLoop(live_config(gnss_url=f"tcp://127.0.0.1:{port}"), clock=ManualClock())
    with loop:
        conn, _ = server.accept()
        for g in fixes[:10]:
            conn.sendall(fix_sentences(g))
            wait_for(loop, lambda lp, n=fixes.index(g) + 1: lp.status().gnss.items >= n, "a fix over TCP")
        # the stream's server is gone: no listener first (else the client, reconnecting within 10 ms, could be
        # accepted by the closing server's backlog and see a second disconnect: flaky 1 in 6), then the close
        server.close()
        conn.close()
        wait_for(loop, lambda lp: "gnss-reconnecting" in lp.status().faults, "gnss-reconnecting")
        assert loop.status().gnss.disconnects == 1
        server = socket.create_server(("127.0.0.1", port))  # it comes back on the same port
        server.settimeout(WAIT_S)
        conn, _ = server.accept()
        wait_for(loop, lambda lp: lp.status().gnss.state == SourceState.CONNECTED and lp.status().gnss.connects == 2, "reconnected")
        for k, g in enumerate(fixes[10:20], start=11):
            conn.sendall(fix_sentences(g))
            wait_for(loop, lambda lp, n=k: lp.status().gnss.items >= n, "a fix after the reconnect")
        st = loop.stop()
        conn.close()
        server.close()
    assert st.gnss.items == 20 and st.faults == ()


def test_can_silence_then_resume(inputs):
    clock = ManualClock()
    fixes, frames = drive_window(inputs, inputs[0][0].t_s, inputs[0][0].t_s + 4.0)
    with VirtualCan() as vcan:
        loop = LiveLoop(live_config(can_url=f"virtual:{vcan.channel}"), clock=clock)
        with loop:
            wait_for(loop, lambda lp: lp.status().can.connects == 1, "connect")
            half = len(frames) // 2
            for f in frames[:half]:
                vcan.send(f)
            wait_for(loop, lambda lp: lp.status().can.items == half and len(lp.queue) == 0, "frames")
            steps = loop.steps
            assert loop.status().can.state == SourceState.CONNECTED
            clock.advance(1.0)  # nothing on the bus for 1 s > silence_timeout_s
            wait_for(loop, lambda lp: "can-silent" in lp.status().faults, "can-silent")
            assert loop.status().can.state == SourceState.SILENT and loop.running
            for f in frames[half:]:
                vcan.send(f)
            wait_for(loop, lambda lp: lp.status().can.items == len(frames) and not lp.status().faults, "resume")
            st = loop.stop()
    assert st.steps > steps + 100 and st.can.state != SourceState.SILENT


def test_can_flood_of_unmapped_frames(inputs):
    clock = ManualClock()
    frames = drive_window(inputs, inputs[0][0].t_s, inputs[0][0].t_s + 4.0)[1]
    n_flood = 20000
    with VirtualCan() as vcan:
        loop = LiveLoop(live_config(can_url=f"virtual:{vcan.channel}", flood_fps=2000.0, queue_max=1024, silence_timeout_s=5.0), clock=clock)
        with loop:
            wait_for(loop, lambda lp: lp.status().can.connects == 1, "connect")
            third = len(frames) // 3
            for f in frames[:third]:
                vcan.send(f)
            t_flood = frames[third].t_s
            # a faulty ECU floods the bus with an id rtkdr does not use, between real wheel frames
            for k in range(n_flood):
                vcan.send_raw(t_flood, 0x7F0, b"\xff" * 8)
                if k % 1000 == 0:
                    vcan.send(frames[third + k // 1000])
            sent_mapped = third + n_flood // 1000
            wait_for(loop, lambda lp: lp.status().can.ignored == n_flood and lp.status().can.items == sent_mapped, "the flood read")
            clock.advance(1.0)  # closes the 1-s rate window: 20000+ frames/s
            wait_for(loop, lambda lp: "can-flood" in lp.status().faults, "can-flood")
            st = loop.status()
            assert st.can.state == SourceState.FLOOD and st.can.frame_rate_hz > 2000 and st.running
            assert not any("queue full" in k for k in st.drops), st.drops  # unmapped frames never reach the queue
            steps = loop.steps
            for f in frames[sent_mapped:]:
                vcan.send(f)
            wait_for(loop, lambda lp: lp.status().can.items == len(frames), "the rest")
            clock.advance(1.0)  # a normal second: the rate falls back
            wait_for(loop, lambda lp: not lp.status().faults, "recovery")
            st = loop.stop()
    assert st.steps > steps + 100
    assert st.can.ignored == n_flood


def test_queue_drops_oldest_can_frame_first():
    drops: Counter = Counter()
    q = InputQueue(3, drops, threading.Lock())
    q.put(("gnss", 0.0, "fix1"))
    q.put(("frame", 0.0, "frame1"))
    q.put(("frame", 0.0, "frame2"))
    q.put(("gnss", 0.0, "fix2"))  # full: frame1 goes
    assert [q.get(0)[2] for _ in range(3)] == ["fix1", "frame2", "fix2"]
    assert drops == {"queue full: oldest CAN frame dropped": 1}
    for k in range(4):
        q.put(("gnss", 0.0, f"g{k}"))
    assert drops["queue full: oldest input dropped (no CAN frame to drop)"] == 1


def test_late_and_out_of_order_inputs_are_counted(inputs):
    fixes, _ = inputs
    loop = LiveLoop(live_config(), clock=ManualClock())
    with loop:
        t0 = fixes[0].t_s
        put = loop.queue.put
        for k in range(300):  # 3 s of wheel samples with fixes at their times
            t = t0 + 0.01 * k
            put(("sample", 0.0, WheelSpeeds(t, 10.0, 10.0, 10.0, 10.0)))
            if k % 10 == 0:  # a fix stamped exactly at this step's time: on time, not late
                g = fixes[k // 10]
                put(("gnss", 0.0, g._replace(t_s=t)))
        put(("sample", 0.0, WheelSpeeds(t0 + 1.0, 10.0, 10.0, 10.0, 10.0)))  # older than the last step
        put(("gnss", 0.0, GnssFix(t0 - 30.0, fixes[0].lat_deg, fixes[0].lon_deg)))  # before the pose history
        put(("sample", 0.0, WheelSpeeds(t0 + 3.5, 10.0, 10.0, 10.0, 10.0)))
        wait_for(loop, lambda lp: lp.steps == 301 and len(lp.queue) == 0 and not lp.busy, "processing")
        st = loop.stop()
    assert st.drops == {"wheel: not newer than the last step": 1}
    assert st.engine_rejections.get("fix older than the pose history", 0) >= 1
    assert st.late_fixes == 1 and not st.events  # a late fix is the normal case: counted, not an event
    assert st.error == "" and st.outputs == 301

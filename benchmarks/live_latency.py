"""Added latency of ``rtkdr live``: input receipt -> outputs written, on the real comma2k19 drive.

    .venv/bin/python benchmarks/live_latency.py [--speed 2] [--seconds 60]

The drive is played at ``--speed`` x real time into a pty (NMEA GGA/RMC/GST
at 10 Hz, the receiver) and a python-can virtual bus (every can0 frame of the
log, ~1100 frames/s of which 166/s are wheel speeds and yaw rate), with the
full output path on: CAN frames on a second virtual bus, NMEA to a connected
TCP client, and the recorder. For every output step the loop measures
``perf_counter()`` from the moment the source thread got the wheel frame off
the bus to the moment the CAN frames were sent and the NMEA written (the
recorder and the callbacks come after). Prints p50 / p99 / max; target p99 < 5 ms.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import sys
import tempfile
import threading
import time
import tomllib
import tty
import uuid
from pathlib import Path

import can
import numpy as np

from rtkdr.io.drive import load_drive
from rtkdr.io.readers.canmap import parse_can_map
from rtkdr.live import LiveConfig, LiveLoop
from rtkdr.live.feed import candump_frames, fix_sentences, frame_ranks, time_ordered

DATA = Path(__file__).resolve().parents[1] / "src" / "rtkdr" / "data" / "comma2k19-rav4-highway"
TARGET_P99_MS = 5.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--speed", type=float, default=2.0, help="x real time (the drive is 60 s)")
    ap.add_argument("--seconds", type=float, default=60.0, help="drive seconds to play")
    args = ap.parse_args()

    drive = load_drive(DATA)
    t0 = drive.gnss[0].t_s
    fixes = [g for g in drive.gnss if g.t_s < t0 + args.seconds]
    frames = [f for f in candump_frames(DATA / "can.log", channel="can0") if f.t_s < t0 + args.seconds]
    can_map = parse_can_map(tomllib.loads((DATA / "drive.toml").read_text())["can"], DATA)

    tmp = Path(tempfile.mkdtemp(prefix="rtkdr-live-bench-"))
    master, slave = os.openpty()
    tty.setraw(slave)
    tag = uuid.uuid4().hex[:8]
    car, out = f"bench-car-{tag}", f"bench-out-{tag}"
    sender = can.Bus(interface="virtual", channel=car, preserve_timestamps=True)
    listener = can.Bus(interface="virtual", channel=out)
    cfg = LiveConfig(gnss_url=f"serial://{os.ttyname(slave)}", can_url=f"virtual:{car}", can_map=can_map,
                     can_out=f"virtual:{out}", nmea_out="tcp://127.0.0.1:0", record_dir=tmp / "rec")
    loop = LiveLoop(cfg)
    loop.enable_latency_log()
    loop.start()
    client = socket.create_connection(("127.0.0.1", loop.nmea.port))
    stop_drain = threading.Event()

    def drain() -> None:  # the consumers: keep the NMEA socket and the output bus empty
        client.settimeout(0.05)
        while not stop_drain.is_set():
            try:
                client.recv(1 << 16)
            except socket.timeout:
                pass
            while listener.recv(timeout=0) is not None:
                pass

    drainer = threading.Thread(target=drain)
    drainer.start()
    try:
        if not loop.wait_until(lambda lp: lp.status().can.connects and lp.status().gnss.connects and lp.nmea.n_clients, 10):
            print("sources did not connect:", loop.status().summary())
            return 1
        start_wall = time.perf_counter()
        for kind, t, item in time_ordered(fixes, frames, frame_ranks(loop.decoder)):
            due = start_wall + (t - t0) / args.speed
            wait = due - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            if kind == "gnss":
                os.write(master, fix_sentences(item))
            else:
                sender.send(can.Message(timestamp=item.t_s, arbitration_id=item.frame_id,
                                        is_extended_id=item.is_extended, data=item.data))
        loop.wait_until(lambda lp: len(lp.queue) == 0 and not lp.busy, 10)
        wall = time.perf_counter() - start_wall
    finally:
        status = loop.stop()
        stop_drain.set()
        drainer.join()
        client.close()
        sender.shutdown()
        listener.shutdown()
        os.close(master)
        os.close(slave)
        shutil.rmtree(tmp, ignore_errors=True)
    lat = np.asarray(loop.latencies_s) * 1e3
    print(f"rtkdr live latency: comma2k19 {args.seconds:.0f} s at {args.speed:g}x real time ({wall:.1f} s wall), "
          f"{len(frames)} CAN frames, {len(fixes)} NMEA epochs; outputs: CAN + NMEA/TCP + record")
    print(f"{'steps':>8} {'p50 ms':>8} {'p90 ms':>8} {'p99 ms':>8} {'max ms':>8}  target p99 < {TARGET_P99_MS:g} ms")
    print(f"{len(lat):>8} {np.percentile(lat, 50):>8.3f} {np.percentile(lat, 90):>8.3f} "
          f"{np.percentile(lat, 99):>8.3f} {lat.max():>8.3f}  {'ok' if np.percentile(lat, 99) < TARGET_P99_MS else 'MISSED'}")
    print(f"drops: {status.drops or 'none'}; faults at end: {status.faults or 'none'}; "
          f"CAN frames read {status.can.received} (mapped {status.can.items}, ignored {status.can.ignored})")
    return 0 if np.percentile(lat, 99) < TARGET_P99_MS else 1


if __name__ == "__main__":
    sys.exit(main())

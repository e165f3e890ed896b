"""Run inside a network namespace by test_live_busurl.py: ``rtkdr live`` on python-can udp_multicast, in and out.

Sends 3 s of comma2k19's wheel-speed and yaw-rate frames in real time on one
multicast group, runs ``rtkdr live --can udp_multicast:... --can-out
udp_multicast:...`` as a process, listens on the output group, stops rtkdr
with SIGTERM, and prints a JSON summary on stdout.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import can

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_live_common import DATA  # noqa: E402

from rtkdr.live.feed import candump_frames  # noqa: E402
from rtkdr.live.outputs import MOTION_ID, load_output_dbc  # noqa: E402

IN_GROUP, OUT_GROUP, IN_PORT, OUT_PORT = "239.74.163.2", "239.74.163.3", 43113, 43114


def main() -> None:
    rec = Path(sys.argv[1])
    frames = [f for f in candump_frames(DATA / "can.log", channel="can0") if f.frame_id in (0x24, 0xAA)]
    frames = [f for f in frames if f.t_s < frames[0].t_s + 3.0]
    listener = can.Bus(interface="udp_multicast", channel=OUT_GROUP, port=OUT_PORT)
    got: list = []
    done = threading.Event()

    def listen() -> None:  # read as it comes: a UDP socket buffer holds only a few hundred datagrams
        while not done.is_set():
            m = listener.recv(timeout=0.1)
            if m is not None:
                got.append(m)

    reader = threading.Thread(target=listen)
    reader.start()
    sender = can.Bus(interface="udp_multicast", channel=IN_GROUP, port=IN_PORT)
    proc = subprocess.Popen([sys.executable, "-m", "rtkdr.cli.main", "live",
                             "--can", f"udp_multicast:{IN_GROUP}?port={IN_PORT}",
                             "--can-out", f"udp_multicast:{OUT_GROUP}?port={OUT_PORT}&hop_limit=0",
                             "--drive-config", str(DATA / "drive.toml"), "--record", str(rec), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(4.0)  # rtkdr up and listening (python start-up on a loaded 2-core machine)
    t0, w0 = frames[0].t_s, time.monotonic()
    for f in frames:
        wait = (f.t_s - t0) - (time.monotonic() - w0)
        if wait > 0:
            time.sleep(wait)
        sender.send(can.Message(timestamp=f.t_s, arbitration_id=f.frame_id, is_extended_id=f.is_extended, data=f.data))
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    time.sleep(0.3)
    done.set()
    reader.join(5)
    db = load_output_dbc()
    motion = [db.decode_message(MOTION_ID, m.data, decode_choices=False) for m in got if m.arbitration_id == MOTION_ID]
    print(json.dumps({"rc": proc.returncode, "stdout": out.decode(), "stderr": err.decode()[-2000:],
                      "sent": len(frames), "wheel_frames": sum(1 for f in frames if f.frame_id == 0xAA),
                      "out_frames": len(got), "motion": len(motion), "speeds": [d["SPEED"] for d in motion]}))
    listener.shutdown()
    sender.shutdown()


if __name__ == "__main__":
    main()

"""gpsd reads ``--nmea-out``: one TPV per step, MSL altitude with the receiver's geoid separation.

The recipe of docs/live.md, run for real: ``gpsd -N -n -S PORT tcp://127.0.0.1:NMEA_PORT``
and ``gpspipe -w``. The receiver stream is the comma2k19 fixes as a receiver
that reports altitude above MSL and a geoid separation of -32.1 m would send
them (so the ellipsoidal height is unchanged). Skipped when gpsd/gpspipe are
not installed (Debian: ``apt-get install gpsd gpsd-clients``).
"""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import time
from collections import Counter

import pytest

from test_live_common import DATA

from rtkdr.io.drive import load_drive
from rtkdr.live import LiveConfig, LiveLoop
from rtkdr.live.feed import fix_sentences
from rtkdr.live.outputs import _sentence
from test_live_common import can_map_for

pytestmark = pytest.mark.skipif(shutil.which("gpsd") is None or shutil.which("gpspipe") is None,
                                reason="gpsd / gpspipe not installed (apt-get install gpsd gpsd-clients)")
SEP_M = -32.1


def _with_geoid(nmea: bytes) -> bytes:
    """GGA altitude above MSL (= ellipsoidal - sep) and the separation, as a real receiver reports them."""
    out = []
    for line in nmea.split(b"\r\n"):
        if line.startswith(b"$GNGGA"):
            f = line[1:line.index(b"*")].decode().split(",")
            f[9] = f"{float(f[9]) - SEP_M:.3f}"
            f[11] = f"{SEP_M:.3f}"
            out.append(_sentence(",".join(f)))
        elif line:
            out.append(line + b"\r\n")
    return b"".join(out)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_gpsd_one_tpv_per_step_with_msl_altitude(tmp_path):
    drive = load_drive(DATA)
    nmea = tmp_path / "gnss.nmea"
    nmea.write_bytes(_with_geoid(b"".join(fix_sentences(g) for g in drive.gnss)))
    steps = []
    cfg = LiveConfig(gnss_url=f"file://{nmea}", can_url=f"file://{DATA / 'can.log'}", can_map=can_map_for(DATA),
                     nmea_out="tcp://127.0.0.1:0", speed=1.0)
    beats = []
    loop = LiveLoop(cfg, on_output=lambda s, o: steps.append((s.t_s, o)), on_heartbeat=lambda o: beats.append(o.t_s))
    gport = _free_port()
    gpsd = pipe = None
    try:
        loop.start()
        # gpsd joins at the very start (before the first position), as a service started with rtkdr would
        gpsd = subprocess.Popen(["gpsd", "-N", "-n", "-S", str(gport), f"tcp://127.0.0.1:{loop.nmea.port}"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", gport), timeout=1).close()
                break
            except OSError:
                time.sleep(0.05)
        pipe = subprocess.run(["gpspipe", "-w", "-n", "700", f"127.0.0.1:{gport}"], capture_output=True, timeout=30)
    finally:
        loop.stop()
        if gpsd is not None:
            gpsd.terminate()
            gpsd.wait(10)
    reports = [json.loads(ln) for ln in pipe.stdout.decode().splitlines() if ln.startswith("{")]
    tpv = [r for r in reports if r["class"] == "TPV" and "time" in r]
    assert len(tpv) > 300, pipe.stdout[-2000:]
    per_time = Counter(r["time"] for r in tpv)
    # one TPV per output: per step (two wheel steps may fall in one millisecond) and per gnss-only heartbeat
    steps_per_ms = Counter(round(t, 3) for t, _ in steps) + Counter(round(t, 3) for t in beats)
    for t_iso, n in per_time.items():
        from datetime import datetime

        t = round(datetime.fromisoformat(t_iso.replace("Z", "+00:00")).timestamp(), 3)
        # at most one TPV per step, not one per sentence (GGA + RMC gave two); gpsd may merge two outputs stamped
        # in the same millisecond (a step and a heartbeat) into one epoch
        assert 1 <= n <= steps_per_ms[t], (t_iso, n, steps_per_ms[t])
    assert all(r["mode"] == 3 for r in tpv)
    by_t = {round(t, 3): o for t, o in steps}
    checked = 0
    from datetime import datetime

    for r in tpv[5:]:
        t = round(datetime.fromisoformat(r["time"].replace("Z", "+00:00")).timestamp(), 3)
        o = by_t.get(t)
        if o is None or steps_per_ms[t] != 1:
            continue  # a heartbeat, or two steps in one millisecond
        assert abs(r["geoidSep"] - SEP_M) < 1e-3
        assert abs(r["altMSL"] - (o.last_height_m - SEP_M)) < 2e-3  # MSL = ellipsoidal - separation
        assert abs(r["altHAE"] - o.last_height_m) < 2e-3
        assert abs(r["lat"] - o.lat_deg) < 1e-8 and abs(r["lon"] - o.lon_deg) < 1e-8
        checked += 1
    assert checked > 300

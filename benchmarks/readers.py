"""Reader throughput on the raw logs of a synthetic 1-hour drive.

Generates (seeded) into a temp dir:
  * gnss.nmea: 10 Hz GGA + RMC + GST,
  * can.log: candump -L with 100 Hz WHEEL_SPEEDS (4 wheels) and KINEMATICS (yaw
    rate + two accelerometer axes) among ~2000 frames/s of other traffic using
    the comma2k19 DBC's other message ids,
then reads them with rtkdr's readers and prints file, size, records, seconds, records/s.
Target: everything read in under 60 s on one core.

Run: .venv/bin/python benchmarks/readers.py [--minutes 60] [--keep DIR]
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cantools
import numpy as np

from rtkdr.io.errors import ReadReport
from rtkdr.io.readers import ReaderContext, open_reader, parse_can_map

ROOT = Path(__file__).resolve().parent.parent
DBC = ROOT / "tests" / "data" / "comma2k19-rav4-highway" / "toyota_new_mc_pt_generated.dbc"
SEED = 20240601
GNSS_RATE_HZ = 10
SENSOR_RATE_HZ = 100
OTHER_FRAMES_PER_S = 2000
T0_UNIX_S = 1_717_200_000.0  # 2024-06-01 00:00:00 UTC
LAT0_DEG, LON0_DEG = 48.137, 11.575
M_PER_DEG_LAT = 111_320.0
TARGET_S = 60.0
KNOT_MPS = 1852.0 / 3600.0

CAN_TOML = {
    "dbc": DBC.name,
    "channel": "can0",
    "wheel_speed_fl": {"message": "WHEEL_SPEEDS", "signal": "WHEEL_SPEED_FL", "unit": "kph"},
    "wheel_speed_fr": {"message": "WHEEL_SPEEDS", "signal": "WHEEL_SPEED_FR", "unit": "kph"},
    "wheel_speed_rl": {"message": "WHEEL_SPEEDS", "signal": "WHEEL_SPEED_RL", "unit": "kph"},
    "wheel_speed_rr": {"message": "WHEEL_SPEEDS", "signal": "WHEEL_SPEED_RR", "unit": "kph"},
    "yaw_rate": {"message": "KINEMATICS", "signal": "YAW_RATE", "unit": "deg/s"},
    "acc_x": {"message": "KINEMATICS", "signal": "ACCEL_X", "unit": "m/s^2"},
    "acc_y": {"message": "KINEMATICS", "signal": "ACCEL_Y", "unit": "m/s^2"},
}


def _nmea(body: str) -> str:
    ck = 0
    for ch in body.encode():
        ck ^= ch
    return f"${body}*{ck:02X}\r\n"


def _dm(value: float, deg_digits: int) -> str:
    d = int(abs(value))
    return f"{d:0{deg_digits}d}{(abs(value) - d) * 60:08.5f}"


def speed_profile_mps(t: np.ndarray) -> np.ndarray:
    """A smooth city/highway speed profile [m/s] (deterministic)."""
    return 14.0 + 8.0 * np.sin(2 * math.pi * t / 600.0) + 3.0 * np.sin(2 * math.pi * t / 47.0)


def write_nmea(path: Path, seconds: int) -> None:
    n = seconds * GNSS_RATE_HZ
    t = np.arange(n) / GNSS_RATE_HZ
    v = speed_profile_mps(t)
    dist = np.cumsum(v) / GNSS_RATE_HZ
    lat = LAT0_DEG + dist / M_PER_DEG_LAT * 0.7
    lon = LON0_DEG + dist / (M_PER_DEG_LAT * math.cos(math.radians(LAT0_DEG))) * 0.7
    with open(path, "w", newline="") as f:
        for i in range(n):
            ts = T0_UNIX_S + t[i]
            tod = ts % 86400.0
            hh, mm, ss = int(tod // 3600), int(tod % 3600 // 60), tod % 60
            hms = f"{hh:02d}{mm:02d}{ss:05.2f}"
            la, lo = _dm(lat[i], 2), _dm(lon[i], 3)
            f.write(_nmea(f"GNRMC,{hms},A,{la},N,{lo},E,{v[i] / KNOT_MPS:.3f},45.0,010624,,,R"))
            f.write(_nmea(f"GNGGA,{hms},{la},N,{lo},E,4,18,0.7,520.3,M,47.1,M,1.0,0001"))
            f.write(_nmea(f"GNGST,{hms},0.8,0.02,0.015,45.0,0.014,0.012,0.030"))


def write_candump(path: Path, seconds: int, rng: np.random.Generator) -> None:
    db = cantools.database.load_file(str(DBC), strict=False)
    ws, kin = db.get_message_by_name("WHEEL_SPEEDS"), db.get_message_by_name("KINEMATICS")
    mapped = {ws.frame_id, kin.frame_id}
    others = [m for m in db.messages if m.frame_id not in mapped and not m.is_extended_frame]
    other_ids = np.array([m.frame_id for m in others])
    other_len = np.array([m.length for m in others])
    per_s = SENSOR_RATE_HZ
    with open(path, "w") as f:
        for s in range(seconds):
            v_kph = float(speed_profile_mps(np.array([s]))[0]) * 3.6
            ws_hex = ws.encode({"WHEEL_SPEED_FL": v_kph, "WHEEL_SPEED_FR": v_kph + 0.1, "WHEEL_SPEED_RL": v_kph - 0.1,
                                "WHEEL_SPEED_RR": v_kph, "WHEEL_SPEED_FL_FAULT": 0, "WHEEL_SPEED_FR_FAULT": 0,
                                "WHEEL_SPEED_RL_FAULT": 0, "WHEEL_SPEED_RR_FAULT": 0}, strict=False).hex().upper()
            kin_hex = kin.encode({"YAW_RATE": 2.0 * math.sin(s / 30.0), "ACCEL_X": 0.3, "ACCEL_Y": 0.1}, strict=False).hex().upper()
            # other traffic: random known ids, random payloads of their DBC length
            k = rng.integers(0, len(others), OTHER_FRAMES_PER_S)
            payload = rng.bytes(int(other_len[k].sum())).hex().upper()
            t_other = T0_UNIX_S + s + np.sort(rng.random(OTHER_FRAMES_PER_S))
            t_sensor = T0_UNIX_S + s + np.arange(per_s) / per_s
            lines: list[tuple[float, str]] = []
            pos = 0
            for j in range(OTHER_FRAMES_PER_S):
                n2 = 2 * int(other_len[k[j]])
                lines.append((t_other[j], f"({t_other[j]:.6f}) can0 {other_ids[k[j]]:03X}#{payload[pos:pos + n2]}\n"))
                pos += n2
            for j in range(per_s):
                lines.append((t_sensor[j], f"({t_sensor[j]:.6f}) can0 0AA#{ws_hex}\n"))
                lines.append((t_sensor[j] + 2e-4, f"({t_sensor[j] + 2e-4:.6f}) can0 024#{kin_hex}\n"))
            lines.sort(key=lambda x: x[0])
            f.write("".join(line for _, line in lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--keep", type=Path, default=None, help="write the logs here and keep them")
    args = ap.parse_args(argv)
    seconds = int(args.minutes * 60)
    out = args.keep or Path(tempfile.mkdtemp(prefix="rtkdr-bench-"))
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(DBC, out / DBC.name)
    rng = np.random.default_rng(SEED)
    t = time.perf_counter()
    write_nmea(out / "gnss.nmea", seconds)
    write_candump(out / "can.log", seconds, rng)
    print(f"generated {seconds} s of logs in {time.perf_counter() - t:.1f} s -> {out}", file=sys.stderr)

    ctx = ReaderContext(can_map=parse_can_map(CAN_TOML, out))
    rows = []
    total = 0.0
    for name in ("gnss.nmea", "can.log"):
        rep = ReadReport(name)
        t = time.perf_counter()
        n = sum(1 for _ in open_reader(out / name, report=rep, context=ctx))
        dt_s = time.perf_counter() - t
        total += dt_s
        rows.append((name, (out / name).stat().st_size / 1e6, n, dt_s, rep))
    print(f"{'file':<12} {'size MB':>8} {'records':>9} {'seconds':>8} {'records/s':>10}")
    for name, mb, n, dt_s, rep in rows:
        print(f"{name:<12} {mb:8.1f} {n:9d} {dt_s:8.2f} {n / dt_s:10.0f}")
        print(f"  {rep.summary()}")
    print(f"total read time {total:.1f} s (target < {TARGET_S:.0f} s): {'OK' if total < TARGET_S else 'TOO SLOW'}")
    if args.keep is None:
        shutil.rmtree(out)
    return 0 if total < TARGET_S else 1


if __name__ == "__main__":
    raise SystemExit(main())

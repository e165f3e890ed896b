"""Throughput and step latency of the estimator core on a 1-hour synthetic 100 Hz stream.

    .venv/bin/python benchmarks/throughput.py [--minutes 60]

Inputs: wheel speed, yaw rate and IMU at 100 Hz, RTK GNSS at 10 Hz, on a
winding, hilly road. Prints a table: input samples/s (target >= 200,000 on
one core), step latency p50 / p99 / max (target p99 < 0.2 ms), and the core's
memory at 1/6 and at the end of the stream (target: flat).
"""

from __future__ import annotations

import argparse
import gc
import math
import time
import tracemalloc

import numpy as np

from rtkdr.core import Engine, GnssPosition, Imu, Params, WheelSpeed, YawRate

RATE_HZ = 100.0
GNSS_EVERY = 10  # 10 Hz GNSS
G = 9.80665
TARGET_SAMPLES_PER_S = 200_000
TARGET_P99_MS = 0.2
REPEATS = 3


E2E_RATE_HZ = 50.0
E2E_GNSS_HZ = 1.0
LAT0_DEG, LON0_DEG = 37.16, 127.07
EARTH_R_M = 6_378_137.0


def write_bench_drive(folder, minutes: float = 26.0, seed: int = 0) -> int:
    """Write a drive folder: wheels (one speed), yaw rate and IMU at 50 Hz, RTK GNSS at 1 Hz; returns the sample count.

    A winding, hilly road at 15-30 m/s; a yaw-rate offset of 0.2 deg/s and a wheel scale of 1.012 to learn.
    Written with numpy (the benchmark's own data, not rtkdr's writers).
    """
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * E2E_RATE_HZ)
    dt = 1.0 / E2E_RATE_HZ
    t = 1.7e9 + np.arange(n) * dt
    tau = t - t[0]
    ramp = np.clip(tau / 20.0, 0.0, 1.0)  # start at rest: the estimator initialises at standstill
    v = ramp * (22.0 + 6.0 * np.sin(tau / 70.0))
    w = ramp * 0.06 * np.sin(tau / 29.0)
    slope = 0.03 * np.sin(tau / 53.0)
    yaw = np.cumsum(w) * dt
    d = v * dt * np.cos(slope)
    east = np.cumsum(d * np.cos(yaw))
    north = np.cumsum(d * np.sin(yaw))
    up = 60.0 + np.cumsum(v * dt * np.sin(slope))
    k = np.arange(0, n, int(E2E_RATE_HZ / E2E_GNSS_HZ))
    lat = LAT0_DEG + np.degrees((north[k] + rng.normal(0, 0.015, k.size)) / EARTH_R_M)
    lon = LON0_DEG + np.degrees((east[k] + rng.normal(0, 0.015, k.size)) / (EARTH_R_M * math.cos(math.radians(LAT0_DEG))))
    gnss = np.column_stack([t[k], lat, lon, up[k] + rng.normal(0, 0.03, k.size), np.full(k.size, 4.0), np.full(k.size, 0.02)])
    np.savetxt(folder / "gnss.csv", gnss, fmt=["%.6f", "%.10f", "%.10f", "%.4f", "%d", "%.4f"], delimiter=",",
               header="t_s,lat_deg,lon_deg,height_m,fix,h_std_m", comments="")
    speed = np.round(v * 1.012 * 3.6 / 0.01) * 0.01 / 3.6  # 0.01 km/h CAN resolution
    np.savetxt(folder / "wheels.csv", np.column_stack([t, speed]), fmt=["%.6f", "%.6f"], delimiter=",", header="t_s,speed_mps", comments="")
    yr_dps = np.round((np.degrees(w) + 0.2 + rng.normal(0, 0.03, n)) / 0.01) * 0.01
    np.savetxt(folder / "yaw_rate.csv", np.column_stack([t, yr_dps]), fmt=["%.6f", "%.2f"], delimiter=",", header="t_s,yaw_rate_dps", comments="")
    acc_x = G * np.sin(slope) + np.gradient(v, dt) + rng.normal(0, 0.05, n)
    acc_z = G * np.cos(slope) + rng.normal(0, 0.05, n)
    gyro_y = -np.degrees(np.gradient(slope, dt)) + rng.normal(0, 0.1, n)
    np.savetxt(folder / "imu.csv", np.column_stack([t + dt / 2, acc_x, acc_z, gyro_y]), fmt=["%.6f", "%.5f", "%.5f", "%.5f"],
               delimiter=",", header="t_s,acc_x_mps2,acc_z_mps2,gyro_y_dps", comments="")
    (folder / "drive.toml").write_text('name = "throughput-26min"\ndescription = "benchmarks/throughput.py: 50 Hz CAN + IMU, 1 Hz RTK"\n', encoding="utf-8")
    return 3 * n + k.size


def synthetic_stream(minutes: float, seed: int = 0) -> list:
    """A time-ordered list of samples for ``minutes`` of driving (vectorised, then wrapped)."""
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * RATE_HZ)
    t = 1.7e9 + np.arange(n) / RATE_HZ
    tau = t - t[0]
    v = 20.0 + 5.0 * np.sin(tau / 60.0)
    w = 0.05 * np.sin(tau / 23.0)
    slope = 0.04 * np.sin(tau / 41.0)
    yaw = np.cumsum(w) / RATE_HZ
    d = v / RATE_HZ * np.cos(slope)
    east = np.cumsum(d * np.cos(yaw))
    north = np.cumsum(d * np.sin(yaw))
    up = np.cumsum(v / RATE_HZ * np.sin(slope))
    yr = w + math.radians(0.2) + rng.normal(0, math.radians(0.05), n)
    acc_x = G * np.sin(slope) + rng.normal(0, 0.05, n)
    acc_z = G * np.cos(slope) + rng.normal(0, 0.05, n)
    gyro_y = -np.gradient(slope, tau) + rng.normal(0, 0.002, n)
    ge = east + rng.normal(0, 0.01, n)
    gn = north + rng.normal(0, 0.01, n)
    out: list = []
    for k in range(n):
        tk = float(t[k])
        out.append(YawRate(tk, float(yr[k])))
        out.append(Imu(tk, float(acc_x[k]), math.nan, float(acc_z[k]), math.nan, float(gyro_y[k]), math.nan))
        out.append(WheelSpeed(tk, float(v[k] * 1.01)))
        if k % GNSS_EVERY == 0:
            out.append(GnssPosition(tk, float(ge[k]), float(gn[k]), float(up[k]), 4, 0.02))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    args = ap.parse_args()
    print(f"generating {args.minutes:.0f} min of 100 Hz inputs ...", flush=True)
    samples = synthetic_stream(args.minutes)
    n = len(samples)

    # 1) throughput: the plain loop a replay runs, REPEATS times (the best is the machine's speed, the
    #    median shows how noisy the machine was; these machines are shared)
    walls = []
    for _ in range(REPEATS):
        eng = Engine(Params())
        add = eng.add
        gc.collect()
        t0 = time.perf_counter()
        for s in samples:
            add(s)
        walls.append(time.perf_counter() - t0)
    wall = min(walls)
    final = eng.state()

    # 2) latency of every call (a separate pass: timing every call costs time itself)
    eng = Engine(Params())
    add = eng.add
    lat_ns = np.empty(n, dtype=np.int64)
    clock = time.perf_counter_ns
    for i, s in enumerate(samples):
        a = clock()
        add(s)
        lat_ns[i] = clock() - a

    # 3) memory of the core over the stream (no outputs kept): traced allocations at 1/6 and at the end
    eng = Engine(Params())
    add = eng.add
    mark = n // 6
    tracemalloc.start()
    for s in samples[: mark + 1]:
        add(s)
    gc.collect()
    mem_mark = tracemalloc.get_traced_memory()[0]
    for s in samples[mark + 1 :]:
        add(s)
    gc.collect()
    mem_end = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    lat_ms = lat_ns / 1e6
    p50, p99 = np.percentile(lat_ms, [50, 99])
    rate = n / wall
    drive_s = args.minutes * 60

    rows = [
        ("input samples", f"{n:,}", ""),
        ("drive time", f"{drive_s:,.0f} s", ""),
        ("core wall time", f"{wall:.2f} s", f"{drive_s / wall:,.0f}x real time"),
        ("throughput (best)", f"{rate:,.0f} samples/s", f"target >= {TARGET_SAMPLES_PER_S:,}: {'PASS' if rate >= TARGET_SAMPLES_PER_S else 'FAIL'}"),
        (f"throughput (median of {REPEATS})", f"{n / sorted(walls)[len(walls) // 2]:,.0f} samples/s", ""),
        ("step latency p50", f"{p50 * 1000:.1f} us", ""),
        ("step latency p99", f"{p99 * 1000:.1f} us", f"target < {TARGET_P99_MS * 1000:.0f} us: {'PASS' if p99 < TARGET_P99_MS else 'FAIL'}"),
        ("step latency max", f"{lat_ms.max() * 1000:.0f} us", "(includes GC pauses)"),
        ("core memory at 1/6", f"{mem_mark / 1024:.0f} KiB", ""),
        ("core memory at end", f"{mem_end / 1024:.0f} KiB", f"flat: {'PASS' if mem_end <= mem_mark * 1.05 + 65536 else 'FAIL'}"),
        ("final mode / h_std", f"{final.mode} / {final.h_std_m:.3f} m", ""),
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print(f"\n{'metric':<{w0}}  {'value':>{w1}}  note")
    print("-" * (w0 + w1 + 40))
    for a, b, c in rows:
        print(f"{a:<{w0}}  {b:>{w1}}  {c}")


if __name__ == "__main__":
    main()

"""Speed end to end (issue 13): rtkdr run as a user sees it, the core alone, a plain reference EKF, sweeps.

    .venv/bin/python benchmarks/throughput.py                    # end to end + core (~2 min)
    .venv/bin/python benchmarks/throughput.py --sweep --drives 50 --sets 8   # + the sweep scaling figure

In one run on the same machine, side by side:

1. ``rtkdr run`` as a process on a 26-minute drive (wheel speed, yaw rate and IMU at 50 Hz, RTK GNSS at
   1 Hz: 235,560 samples), written as CSVs into a temp folder by :func:`write_bench_drive`; its split
   into load / engine / write (in-process, no profiler);
2. the core alone (``Engine.add`` over the same drive's merged samples), pure and, when built (``make fast``),
   compiled (:mod:`rtkdr.compiled`); ``rtkdr run`` and the 1-hour stream use the compiled one when it is built;
3. a reference EKF written here (:func:`reference_ekf`): pure Python, the csv module, a unicycle model
   with yaw-rate bias and wheel-scale states and a Mahalanobis gate, run as a process on the same CSVs;
4. the 1-hour 100 Hz synthetic stream through the core: samples/s, step latency p50/p99, memory;
5. with ``--sweep``: ``rtkdr sweep``'s engine (Dask LocalCluster) with 1 and with 2 single-threaded
   workers over N drives x M parameter sets; the speed-up and whether the results are identical.

And ``rtkdr run --smooth`` (the factor graph, issue 25.7) on the same drive as a process.

Also the start every call pays: ``rtkdr run --help`` and ``rtkdr run`` on a 12-second drive, as processes.

Targets: start-up < 0.3 s each; end to end >= 250,000 samples/s and <= 0.5 x the reference EKF's time; --smooth
<= 1.0 x the reference EKF's time; core on the 1-hour
stream >= 300,000 samples/s, p99 < 0.2 ms, memory flat; sweep 2 workers >= 1.7 x faster than 1.
Prints a PASS/FAIL table; exit 1 on any FAIL. The machines are shared: each time is the best of
``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import csv
import gc
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from rtkdr.compiled import engine_class, status as compiled_status
from rtkdr.core import Engine, GnssPosition, Imu, Params, WheelSpeed, YawRate

FAST = engine_class()  # the compiled engine when built (make fast) and current, else the pure one

RATE_HZ = 100.0
GNSS_EVERY = 10  # 10 Hz GNSS
G = 9.80665
TARGET_E2E_SAMPLES_PER_S = 250_000
TARGET_E2E_VS_REFERENCE = 0.5
TARGET_SMOOTH_VS_REFERENCE = 1.0  # issue 25.7: rtkdr run --smooth end to end, x the reference EKF's time
TARGET_CORE_SAMPLES_PER_S = 300_000
TARGET_P99_MS = 0.2
TARGET_SWEEP_SPEEDUP = 1.7
TARGET_START_S = 0.3
START_DRIVE_MINUTES = 0.2  # "a run start": rtkdr run on a 12-second drive is start-up, imports and summary
REPEATS = 3

E2E_RATE_HZ = 50.0
E2E_GNSS_HZ = 1.0
LAT0_DEG, LON0_DEG = 37.16, 127.07
EARTH_R_M = 6_378_137.0


def write_bench_drive(folder, minutes: float = 26.0, seed: int = 0) -> int:
    """Write a drive folder: wheels (one speed), yaw rate and IMU at 50 Hz, RTK GNSS at 1 Hz; returns the sample count.

    A winding, hilly road at 16-28 m/s (from rest); a yaw-rate offset of 0.2 deg/s and a wheel scale of
    1.012 to learn; reference.csv holds the truth at 10 Hz. Written with numpy (the benchmark's own
    data, not rtkdr's writers); the same seed gives the same files.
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
    r = np.arange(0, n, int(E2E_RATE_HZ / 10.0))  # truth at 10 Hz (for sweeps: they evaluate against it)
    ref_lat = LAT0_DEG + np.degrees(north[r] / EARTH_R_M)
    ref_lon = LON0_DEG + np.degrees(east[r] / (EARTH_R_M * math.cos(math.radians(LAT0_DEG))))
    heading = np.mod(90.0 - np.degrees(yaw[r]), 360.0)
    np.savetxt(folder / "reference.csv", np.column_stack([t[r], ref_lat, ref_lon, up[r], heading, v[r]]),
               fmt=["%.6f", "%.10f", "%.10f", "%.4f", "%.6f", "%.6f"], delimiter=",",
               header="t_s,lat_deg,lon_deg,height_m,heading_deg,speed_mps", comments="")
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



# --------------------------------------------------------------------------- the reference EKF
CHI2_GATE_2DOF = 13.82  # 99.9 % of a 2-dof chi-square: a fix beyond it is rejected
RESET_AFTER_REJECTIONS = 5  # fixes gated in a row: the filter restarts its position on the fix


def _read_csv(path: Path) -> tuple[list[str], list[list[float]]]:
    """Header and float rows (empty cell -> nan) of a CSV, skipping # comment lines: the csv module only."""
    with path.open(newline="", encoding="utf-8") as f:
        rows = (r for r in csv.reader(f) if r and not r[0].startswith("#"))
        header = next(rows)
        return header, [[float(c) if c else math.nan for c in r] for r in rows]


def reference_ekf(folder: Path, out_path: Path) -> dict[str, float]:
    """A plain EKF over a drive folder: state [east, north, yaw, yaw-rate bias, wheel scale], pure Python.

    Predicts at every wheel sample with the latest yaw rate (unicycle), updates with every GNSS fix
    (position, its std as noise) unless the fix's Mahalanobis distance is beyond the 99.9 % gate, and
    writes one row per wheel sample (t, east, north, yaw) with the csv module, as rtkdr run writes a track.
    """
    _, gnss = _read_csv(folder / "gnss.csv")
    _, wheels = _read_csv(folder / "wheels.csv")
    _, yaw_rate = _read_csv(folder / "yaw_rate.csv")
    _, imu = _read_csv(folder / "imu.csv")  # read like the others; the model has no use for it
    events = [(r[0], 2, r) for r in gnss] + [(r[0], 1, r) for r in wheels] + [(r[0], 0, r) for r in yaw_rate] + [(r[0], 3, r) for r in imu]
    events.sort(key=lambda e: (e[0], e[1]))
    lat0, lon0 = gnss[0][1], gnss[0][2]
    k_n = math.pi / 180.0 * EARTH_R_M
    k_e = k_n * math.cos(math.radians(lat0))
    x = [0.0, 0.0, 0.0, 0.0, 1.0]
    P = [[0.0] * 5 for _ in range(5)]
    q_pos, q_yaw, q_bias, q_scale = 0.1**2, math.radians(0.1) ** 2, math.radians(0.002) ** 2, 1e-6**2
    w = 0.0
    t_last = None
    first = None
    initialised = False
    n_rejected = n_updates = n_resets = n_in_row = 0
    out = out_path.open("w", newline="", encoding="utf-8")
    writer = csv.writer(out)
    writer.writerow(["t_s", "east_m", "north_m", "yaw_rad"])
    for t, kind, r in events:
        if kind == 0:
            w = math.radians(r[1])
        elif kind == 1:
            dt = 0.0 if t_last is None else t - t_last
            t_last = t
            if initialised and dt > 0.0:
                vm = r[1]
                v = x[4] * vm
                c, s_ = math.cos(x[2]), math.sin(x[2])
                x[0] += v * c * dt
                x[1] += v * s_ * dt
                x[2] += (w - x[3]) * dt
                # P = F P F^T + Q with F = I + the five non-zero Jacobian terms, written out (F is sparse)
                a02, a04, a12, a14 = -v * s_ * dt, vm * c * dt, v * c * dt, vm * s_ * dt
                p0, p1, p2, p3, p4 = P
                f0 = [p0[j] + a02 * p2[j] + a04 * p4[j] for j in range(5)]
                f1 = [p1[j] + a12 * p2[j] + a14 * p4[j] for j in range(5)]
                f2 = [p2[j] - dt * p3[j] for j in range(5)]
                P = [[r[0] + a02 * r[2] + a04 * r[4], r[1] + a12 * r[2] + a14 * r[4], r[2] - dt * r[3], r[3], r[4]]
                     for r in (f0, f1, f2, p3, p4)]
                P[0][0] += q_pos * dt
                P[1][1] += q_pos * dt
                P[2][2] += q_yaw * dt
                P[3][3] += q_bias * dt
                P[4][4] += q_scale * dt
            writer.writerow((t, x[0], x[1], x[2]))
        elif kind == 2:
            e, nn = (r[2] - lon0) * k_e, (r[1] - lat0) * k_n
            std = r[5] if len(r) > 5 and math.isfinite(r[5]) else 1.0
            if not initialised:
                if first is None:
                    first = (e, nn)
                elif math.hypot(e - first[0], nn - first[1]) > 5.0:
                    x = [e, nn, math.atan2(nn - first[1], e - first[0]), 0.0, 1.0]
                    P = [[0.0] * 5 for _ in range(5)]
                    for i, p0 in enumerate((std**2, std**2, math.radians(2.0) ** 2, math.radians(0.5) ** 2, 0.02**2)):
                        P[i][i] = p0
                    initialised = True
                continue
            y0, y1 = e - x[0], nn - x[1]
            s00, s01, s11 = P[0][0] + std**2, P[0][1], P[1][1] + std**2
            det = s00 * s11 - s01 * s01
            i00, i01, i11 = s11 / det, -s01 / det, s00 / det
            if y0 * (i00 * y0 + i01 * y1) + y1 * (i01 * y0 + i11 * y1) > CHI2_GATE_2DOF:
                n_rejected += 1
                n_in_row += 1
                if n_in_row >= RESET_AFTER_REJECTIONS:
                    # locked out by its own gate: restart the position on the fix with a wide covariance
                    x[0], x[1] = e, nn
                    for i in range(5):
                        P[0][i] = P[i][0] = P[1][i] = P[i][1] = 0.0
                    P[0][0] = P[1][1] = std**2
                    P[2][2] += math.radians(5.0) ** 2
                    n_resets += 1
                    n_in_row = 0
                continue
            n_in_row = 0
            K = [[P[i][0] * i00 + P[i][1] * i01, P[i][0] * i01 + P[i][1] * i11] for i in range(5)]
            for i in range(5):
                x[i] += K[i][0] * y0 + K[i][1] * y1
            # P - K S K^T: the symmetric form of (I - K H) P (the plain form drifts off symmetric and blows up)
            KS = [(k0 * s00 + k1 * s01, k0 * s01 + k1 * s11) for k0, k1 in K]
            P = [[P[i][j] - (KS[i][0] * K[j][0] + KS[i][1] * K[j][1]) for j in range(5)] for i in range(5)]
            n_updates += 1
    out.close()
    return {"samples": len(events), "updates": n_updates, "rejected": n_rejected, "resets": n_resets,
            "bias_dps": math.degrees(x[3]), "scale": x[4]}


# --------------------------------------------------------------------------- measurements
def _rtkdr_command() -> list[str]:
    script = Path(sys.executable).with_name("rtkdr")
    return [str(script)] if script.exists() else [sys.executable, "-m", "rtkdr.cli.main"]


def _process_env() -> dict[str, str]:
    """The environment of a timed process: as after ``pip install``, Python may cache the modules' bytecode
    (PYTHONDONTWRITEBYTECODE, set on some CI machines, would recompile every rtkdr module on every call)."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _best_wall(cmd: list[str], repeats: int) -> float:
    """Best wall time [s] of ``repeats`` runs of ``cmd``, after one untimed run (bytecode and file caches warm)."""
    env = _process_env()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        walls.append(time.perf_counter() - t0)
    return min(walls)


def end_to_end(folder: Path, work: Path, repeats: int) -> dict[str, float]:
    """rtkdr run and the reference EKF as processes; rtkdr's load / engine / write split in-process."""
    from rtkdr.io.drive import load_drive
    from rtkdr.io.track import write_track_csv
    from rtkdr.replay import params_for_drive, run_drive
    from rtkdr.replay.run import merged_samples, plane_for

    e2e = _best_wall([*_rtkdr_command(), "run", str(folder), "-o", str(work / "track.csv")], repeats)
    smooth = _best_wall([*_rtkdr_command(), "run", str(folder), "-o", str(work / "track_smooth.csv"), "--smooth"], repeats)
    ref = _best_wall([sys.executable, __file__, "--reference-ekf", str(folder), str(work / "reference_track.csv")], repeats)
    splits = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        drive = load_drive(folder)
        t1 = time.perf_counter()
        result = run_drive(drive, params_for_drive(drive))
        t2 = time.perf_counter()
        write_track_csv(result.track, work / "track_inprocess.csv")
        t3 = time.perf_counter()
        splits.append((t1 - t0, t2 - t1, t3 - t2))
    load_s, run_s, write_s = (min(s[i] for s in splits) for i in range(3))
    # the core alone: Engine.add over the merged samples, nothing kept
    params = params_for_drive(drive)
    samples = list(merged_samples(drive, plane_for(drive, params), []))
    core = {"core_s": min(_core_walls(Engine, params, samples, repeats))}
    if FAST is not Engine:
        core["core_fast_s"] = min(_core_walls(FAST, params, samples, repeats))
    return {"e2e_s": e2e, "smooth_s": smooth, "ref_s": ref, "load_s": load_s, "run_s": run_s, "write_s": write_s, **core,
            "n": len(samples), "rows": len(result.track)}


def start_up(work: Path, repeats: int) -> dict[str, float]:
    """``rtkdr run --help`` and ``rtkdr run`` on a 12-second drive, as processes: what every call pays [s]."""
    drive = work / "start_drive"
    write_bench_drive(drive, minutes=START_DRIVE_MINUTES)
    cmd = _rtkdr_command()
    return {"help_s": _best_wall([*cmd, "run", "--help"], max(repeats, 3)),
            "start_s": _best_wall([*cmd, "run", str(drive), "-o", str(work / "start_track.csv")], max(repeats, 3))}


def _core_walls(engine_cls, params: Params, samples: list, repeats: int) -> list[float]:
    """Wall times [s] of ``repeats`` fresh engines each fed every sample (Engine.add, nothing kept)."""
    walls = []
    for _ in range(repeats):
        add = engine_cls(params).add
        gc.collect()
        t0 = time.perf_counter()
        for smp in samples:
            add(smp)
        walls.append(time.perf_counter() - t0)
    return walls


def core_hour(minutes: float, repeats: int) -> dict[str, float]:
    """The 1-hour 100 Hz synthetic stream: throughput, per-call latency, traced memory at 1/6 and at the end."""
    samples = synthetic_stream(minutes)
    n = len(samples)
    walls = _core_walls(FAST, Params(), samples, repeats)
    add = FAST(Params()).add
    lat_ns = np.empty(n, dtype=np.int64)
    clock = time.perf_counter_ns
    for i, s in enumerate(samples):
        a = clock()
        add(s)
        lat_ns[i] = clock() - a
    add = FAST(Params()).add
    mark = n // 6
    tracemalloc.start()
    for s in samples[: mark + 1]:
        add(s)
    gc.collect()
    mem_mark = tracemalloc.get_traced_memory()[0]
    for s in samples[mark + 1:]:
        add(s)
    gc.collect()
    mem_end = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    p50, p99 = np.percentile(lat_ns / 1e6, [50, 99])
    return {"n": n, "wall_s": min(walls), "median_s": sorted(walls)[len(walls) // 2], "p50_ms": p50, "p99_ms": p99,
            "max_ms": lat_ns.max() / 1e6, "mem_mark": mem_mark, "mem_end": mem_end}


def sweep_scaling(work: Path, n_drives: int, n_sets: int, drive_minutes: float) -> dict[str, float]:
    """The same sweep on a Dask LocalCluster with 1 and with 2 workers: wall times and identical results."""
    from rtkdr.sweep import EngineSpec, execute_sweep, plan_sweep

    drives = []
    for k in range(n_drives):
        folder = work / "sweep_drives" / f"drive{k:03d}"
        write_bench_drive(folder, minutes=drive_minutes, seed=100 + k)
        drives.append(folder)
    values = ", ".join(f"{v:.3f}" for v in np.linspace(0.3, 1.2, n_sets))
    plan = plan_sweep(drives, [f"validation.max_error_m=[{values}]"], objective="lat_rms_m")
    out = {"jobs": len(plan.jobs)}
    metrics = {}
    for workers in (2, 1):  # 2 first: the later run has the warmer caches, so the order does not favour the target
        folder = work / f"sweep_out_{workers}"
        shutil.rmtree(folder, ignore_errors=True)  # a journal would make it resume, not run
        marks: dict[str, float] = {}
        t0 = time.perf_counter()
        report = execute_sweep(plan, EngineSpec("dask-local", workers=workers), folder,
                               on_start=lambda *_: marks.setdefault("start", time.perf_counter()),
                               on_result=lambda _: marks.__setitem__("last", time.perf_counter()))
        out[f"wall_{workers}_s"] = time.perf_counter() - t0
        out[f"jobs_{workers}_s"] = marks["last"] - marks["start"]  # without the cluster's start and stop
        # busy workers: the jobs' own wall times over the sweep's (2.0 = both workers busy throughout);
        # whether that becomes a speed-up depends on the cores the other users of the machine leave free
        out[f"occupancy_{workers}"] = sum(r.wall_s for r in report.outcome.results) / out[f"jobs_{workers}_s"]
        out[f"load_{workers}"] = os.getloadavg()[0]
        out[f"failed_{workers}"] = report.outcome.n_failed
        metrics[workers] = {r.job_id: r.metrics for r in report.outcome.results}
    same = metrics[1].keys() == metrics[2].keys() and all(
        m1.keys() == metrics[2][j].keys() and all(
            (math.isnan(v) and math.isnan(metrics[2][j][k])) or v == metrics[2][j][k] for k, v in m1.items())
        for j, m1 in metrics[1].items())
    out["identical"] = float(same)
    out["speedup"] = out["wall_1_s"] / out["wall_2_s"]
    out["jobs_speedup"] = out["jobs_1_s"] / out["jobs_2_s"]
    return out


# --------------------------------------------------------------------------- report
def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="length of the 100 Hz core stream (default 60)")
    ap.add_argument("--e2e-minutes", type=float, default=26.0, help="length of the 50 Hz end-to-end drive (default 26)")
    ap.add_argument("--repeats", type=int, default=REPEATS, help="runs per timing; the best counts (default 3)")
    ap.add_argument("--sweep", action="store_true", help="also measure the sweep scaling (Dask, 1 vs 2 workers)")
    ap.add_argument("--drives", type=int, default=50, help="sweep: simulated drives (default 50)")
    ap.add_argument("--sets", type=int, default=8, help="sweep: parameter sets (default 8)")
    ap.add_argument("--drive-minutes", type=float, default=2.0, help="sweep: minutes per drive (default 2)")
    ap.add_argument("--keep", type=Path, default=None, help="write the drives here and keep them (default: a temp folder)")
    ap.add_argument("--reference-ekf", nargs=2, metavar=("DRIVE", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.reference_ekf:
        reference_ekf(Path(args.reference_ekf[0]), Path(args.reference_ekf[1]))
        return 0
    work = args.keep or Path(tempfile.mkdtemp(prefix="rtkdr-throughput-"))
    rows: list[tuple[str, str, str]] = []
    ok = True
    try:
        print(f"writing a {args.e2e_minutes:g}-minute 50 Hz drive into {work} ...", flush=True)
        drive = work / "drive"
        write_bench_drive(drive, minutes=args.e2e_minutes)
        print("end to end: rtkdr run, the reference EKF, the core ...", flush=True)
        e = end_to_end(drive, work, args.repeats)
        ref_info = reference_ekf(drive, work / "reference_track_check.csv")
        rate = e["n"] / e["e2e_s"]
        ratio = e["e2e_s"] / e["ref_s"]
        ok &= rate >= TARGET_E2E_SAMPLES_PER_S and ratio <= TARGET_E2E_VS_REFERENCE
        engine = "compiled (mypyc)" if FAST is not Engine else f"pure Python (compiled engine {compiled_status()}: make fast)"
        rows += [
            ("engine (rtkdr run, core hour)", engine, "rtkdr.compiled: the hot core modules compiled, bit-identical"),
            ("drive: samples / track rows", f"{e['n']:,} / {e['rows']:,}", f"{args.e2e_minutes:g} min, 50 Hz wheels/yaw rate/IMU, 1 Hz RTK"),
            ("rtkdr run (process)", f"{e['e2e_s']:.2f} s", f"{rate:,.0f} samples/s, target >= {TARGET_E2E_SAMPLES_PER_S:,}: {_verdict(rate >= TARGET_E2E_SAMPLES_PER_S)}"),
            ("  load / run / write", f"{e['load_s']:.2f} / {e['run_s']:.2f} / {e['write_s']:.2f} s", "in-process split (the rest is start-up and the summary)"),
            ("core alone (Engine.add)", f"{e['core_s']:.2f} s", f"{e['n'] / e['core_s']:,.0f} samples/s, pure Python"),
            *([("  compiled (make fast)", f"{e['core_fast_s']:.2f} s",
                f"{e['n'] / e['core_fast_s']:,.0f} samples/s, {e['core_s'] / e['core_fast_s']:.2f} x the pure engine")]
              if "core_fast_s" in e else []),
            ("reference EKF (process)", f"{e['ref_s']:.2f} s", f"pure Python + csv; learned bias {ref_info['bias_dps']:+.3f} deg/s, scale {ref_info['scale']:.4f}, {ref_info['rejected']} fixes gated"),
            ("rtkdr / reference time", f"{ratio:.2f} x", f"target <= {TARGET_E2E_VS_REFERENCE}: {_verdict(ratio <= TARGET_E2E_VS_REFERENCE)}"),
            ("rtkdr run --smooth (process)", f"{e['smooth_s']:.2f} s", f"the factor graph (issue 25.7): {e['smooth_s'] / e['ref_s']:.2f} x the reference EKF, "
             f"target <= {TARGET_SMOOTH_VS_REFERENCE}: {_verdict(e['smooth_s'] / e['ref_s'] <= TARGET_SMOOTH_VS_REFERENCE)}"),
        ]
        ok &= e["smooth_s"] / e["ref_s"] <= TARGET_SMOOTH_VS_REFERENCE
        st = start_up(work, args.repeats)
        ok &= st["help_s"] < TARGET_START_S and st["start_s"] < TARGET_START_S
        rows += [
            ("rtkdr run --help (process)", f"{st['help_s']:.2f} s", f"target < {TARGET_START_S} s: {_verdict(st['help_s'] < TARGET_START_S)}"),
            ("rtkdr run, 12-s drive (process)", f"{st['start_s']:.2f} s", f"a run's start (imports, parse, summary); target < {TARGET_START_S} s: {_verdict(st['start_s'] < TARGET_START_S)}"),
        ]
        print(f"core: the {args.minutes:g}-minute 100 Hz stream ...", flush=True)
        c = core_hour(args.minutes, args.repeats)
        core_rate = c["n"] / c["wall_s"]
        flat = c["mem_end"] <= c["mem_mark"] * 1.05 + 65536
        ok &= core_rate >= TARGET_CORE_SAMPLES_PER_S and c["p99_ms"] < TARGET_P99_MS and flat
        rows += [
            (f"core {args.minutes:g} min 100 Hz", f"{core_rate:,.0f} samples/s", f"{c['n']:,} samples, best of {args.repeats}; target >= {TARGET_CORE_SAMPLES_PER_S:,}: {_verdict(core_rate >= TARGET_CORE_SAMPLES_PER_S)}"),
            ("  step latency p50 / p99", f"{c['p50_ms'] * 1000:.1f} / {c['p99_ms'] * 1000:.1f} us", f"p99 target < {TARGET_P99_MS * 1000:.0f} us: {_verdict(c['p99_ms'] < TARGET_P99_MS)} (max {c['max_ms'] * 1000:.0f} us, GC included)"),
            ("  memory at 1/6 / end", f"{c['mem_mark'] / 1024:.0f} / {c['mem_end'] / 1024:.0f} KiB", f"flat: {_verdict(flat)}"),
        ]
        if args.sweep:
            print(f"sweep: {args.drives} drives x {args.sets} sets on a Dask LocalCluster, 2 then 1 workers ...", flush=True)
            sw = sweep_scaling(work, args.drives, args.sets, args.drive_minutes)
            good = sw["speedup"] >= TARGET_SWEEP_SPEEDUP and sw["identical"] == 1.0 and sw["failed_1"] == 0 == sw["failed_2"]
            ok &= good
            rows += [
                ("sweep jobs", f"{sw['jobs']}", f"{args.drives} drives ({args.drive_minutes:g} min each) x {args.sets} sets"),
                ("sweep 1 / 2 workers", f"{sw['wall_1_s']:.1f} / {sw['wall_2_s']:.1f} s", f"whole sweep (cluster start included); failed {sw['failed_1']:.0f} / {sw['failed_2']:.0f}; results identical: {'yes' if sw['identical'] else 'NO'}"),
                ("  jobs only", f"{sw['jobs_1_s']:.1f} / {sw['jobs_2_s']:.1f} s", f"first submit to last result: {sw['jobs_speedup']:.2f} x"),
                ("  busy workers", f"{sw['occupancy_1']:.2f} / {sw['occupancy_2']:.2f}", f"sum of job times / sweep time; 1-min load average after each: {sw['load_1']:.1f} / {sw['load_2']:.1f} on {os.cpu_count()} cores"),
                ("sweep speed-up", f"{sw['speedup']:.2f} x", f"target >= {TARGET_SWEEP_SPEEDUP}: {_verdict(good)}"),
            ]
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print(f"\n{'metric':<{w0}}  {'value':>{w1}}  note")
    print("-" * (w0 + w1 + 60))
    for a, b, note in rows:
        print(f"{a:<{w0}}  {b:>{w1}}  {note}")
    print(f"\noverall: {_verdict(ok)}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

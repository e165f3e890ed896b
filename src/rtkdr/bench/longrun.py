"""Long-drive health: a looping synthetic drive of many hours through the engine.

The car laps a stadium circuit (straights and constant-rate turns at 20 m/s)
with exact, noise-free sensors; the same drive runs twice, once at the plane
origin and once ``offset`` metres away (positions ~1e6 m). Checked:

- memory: peak RSS (``resource.getrusage``) and traced Python memory
  (``tracemalloc``) at every checkpoint: flat means the engine keeps no
  per-sample state beyond its fixed rings;
- numbers: yaw_rad in [-pi, pi), compass heading in [0, 360), output time
  stamps equal to the input's (unix seconds keep microseconds), and the far
  run equal to the origin run minus the offset (millimetre resolution far
  from the origin), both against the float64 reference integration (the
  exact arcs the sensors were read off).

Samples are generated lazily (a generator): only the engine's memory is measured.
"""

from __future__ import annotations

import math
import resource
import time
import tracemalloc
from dataclasses import dataclass
from typing import Iterator

from rtkdr.core import Engine, Params
from rtkdr.core.angles import compass_deg_from_yaw
from rtkdr.core.types import Fix, GnssPosition, Imu, Mode, WheelSpeed, YawRate
from rtkdr.core.units import STANDARD_GRAVITY_MPS2

RATE_HZ = 50.0  # wheels, yaw rate, IMU
GNSS_EVERY = 5  # 10 Hz GNSS
SPEED_MPS = 20.0
STRAIGHT_S = 25.0  # 500 m straights
TURN_RATE_RPS = 0.2  # R = 100 m
TURN_S = math.pi / TURN_RATE_RPS  # half circle
LAP_S = 2.0 * (STRAIGHT_S + TURN_S)
T0_UNIX_S = 1.7e9  # unix-second stamps (float64: ~0.24 us resolution)
GNSS_STD_M = 0.02


def yaw_rate_at(t_rel_s: float) -> float:
    """Piecewise constant: straight, half turn left, straight, half turn left."""
    u = t_rel_s % LAP_S
    if u < STRAIGHT_S or STRAIGHT_S + TURN_S <= u < 2.0 * STRAIGHT_S + TURN_S:
        return 0.0
    return TURN_RATE_RPS


def stream(hours: float, offset_e_m: float, offset_n_m: float) -> Iterator:
    """Samples in time order; the truth integrated exactly per step (an arc of constant rate)."""
    n = int(hours * 3600.0 * RATE_HZ)
    dt = 1.0 / RATE_HZ
    e = n_ = yaw = 0.0
    for k in range(n):
        t = T0_UNIX_S + k * dt  # each stamp computed from k: no accumulated rounding in the inputs
        w = yaw_rate_at(k * dt)
        yield YawRate(t, w)
        yield Imu(t, 0.0, 0.0, STANDARD_GRAVITY_MPS2, 0.0, 0.0, w)
        if k % GNSS_EVERY == 0:  # before the wheel sample of its stamp: the step at t then has the truth at t
            yield GnssPosition(t, e + offset_e_m, n_ + offset_n_m, 0.0, Fix.RTK_FIXED, GNSS_STD_M)
        yield WheelSpeed(t, SPEED_MPS)
        # advance the truth to the next sample: exact arc (chord along the mean heading)
        w_next = yaw_rate_at((k + 1) * dt)
        w_step = 0.5 * (w + w_next) if w != w_next else w
        d = SPEED_MPS * dt
        dyaw = w_step * dt
        chord = d if dyaw == 0.0 else 2.0 * SPEED_MPS / w_step * math.sin(0.5 * dyaw)
        e += chord * math.cos(yaw + 0.5 * dyaw)
        n_ += chord * math.sin(yaw + 0.5 * dyaw)
        yaw = math.remainder(yaw + dyaw, 2.0 * math.pi)


@dataclass(frozen=True)
class Checkpoint:
    hours: float
    samples: int
    wall_s: float
    peak_rss_mib: float
    traced_mib: float  # nan when tracemalloc is off
    traced_peak_mib: float


@dataclass(frozen=True)
class LongRun:
    hours: float
    checkpoints: list[Checkpoint]
    yaw_in_range: bool
    heading_in_range: bool
    max_time_error_s: float  # |output t_s - input stamp| over all steps
    max_far_minus_origin_m: float  # far run - offset vs the origin run
    max_error_origin_m: float  # origin run vs the reference, after initialisation
    max_error_far_m: float
    steps: int
    fused_share: float


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def run_pair(hours: float, offset_e_m: float = 1.0e6, offset_n_m: float = 4.0e6, checkpoints_h: tuple[float, ...] = (1.0,),
             trace: bool = True, params: Params | None = None) -> LongRun:
    """The same looping drive at the origin and far from it, side by side, step for step."""
    params = params or Params()
    near, far = Engine(params), Engine(params)
    src_near = stream(hours, 0.0, 0.0)
    src_far = stream(hours, offset_e_m, offset_n_m)
    # the reference: the origin stream's own truth, re-integrated alongside (GNSS rows carry it exactly)
    if trace:
        tracemalloc.start()
    marks = sorted(set([h for h in checkpoints_h if h < hours] + [hours]))
    cps: list[Checkpoint] = []
    yaw_ok = heading_ok = True
    max_dt = max_far = max_err_near = max_err_far = 0.0
    steps = fused = 0
    t_start = time.perf_counter()
    samples = 0
    last_truth: tuple[float, float, float] | None = None  # (t, e, n) of the last fix: the reference
    prev_near = None
    next_mark = 0
    for s_near, s_far in zip(src_near, src_far):
        samples += 1
        if isinstance(s_near, GnssPosition):
            last_truth = (s_near.t_s, s_near.east_m, s_near.north_m)
        a, b = near.add(s_near), far.add(s_far)
        if a is None:
            continue
        assert b is not None
        steps += 1
        max_dt = max(max_dt, abs(a.t_s - s_near.t_s), abs(b.t_s - s_far.t_s))
        if a.mode != Mode.INIT:
            fused += 1
            yaw_ok &= -math.pi <= a.yaw_rad < math.pi and -math.pi <= b.yaw_rad < math.pi
            h = compass_deg_from_yaw(a.yaw_rad)
            heading_ok &= 0.0 <= h < 360.0
            max_far = max(max_far, math.hypot(b.east_m - offset_e_m - a.east_m, b.north_m - offset_n_m - a.north_m))
            if last_truth is not None and last_truth[0] == a.t_s:
                # the fix stamped at this step is the truth there
                max_err_near = max(max_err_near, math.hypot(a.east_m - last_truth[1], a.north_m - last_truth[2]))
                max_err_far = max(max_err_far, math.hypot(b.east_m - offset_e_m - last_truth[1], b.north_m - offset_n_m - last_truth[2]))
        prev_near = a
        t_h = (a.t_s - T0_UNIX_S) / 3600.0
        if next_mark < len(marks) and t_h >= marks[next_mark] - 0.5 / RATE_HZ / 3600.0:
            cur, peak = tracemalloc.get_traced_memory() if trace else (math.nan, math.nan)
            cps.append(Checkpoint(marks[next_mark], samples, time.perf_counter() - t_start, _rss_mib(), cur / 2**20, peak / 2**20))
            next_mark += 1
    if next_mark < len(marks):  # the stream ended a sample before the last mark
        cur, peak = tracemalloc.get_traced_memory() if trace else (math.nan, math.nan)
        cps.append(Checkpoint(hours, samples, time.perf_counter() - t_start, _rss_mib(), cur / 2**20, peak / 2**20))
    if trace:
        tracemalloc.stop()
    del prev_near
    return LongRun(hours, cps, yaw_ok, heading_ok, max_dt, max_far, max_err_near, max_err_far, steps, fused / max(steps, 1))


def table(run: LongRun) -> str:
    lines = [f"long run: {run.hours:g} h looping drive, {run.steps:,} steps per engine, fused {run.fused_share:.1%}",
             "", "| at | samples | wall [s] | peak RSS [MiB] | traced now [MiB] | traced peak [MiB] |", "| --- | --- | --- | --- | --- | --- |"]
    for c in run.checkpoints:
        lines.append(f"| {c.hours:g} h | {c.samples:,} | {c.wall_s:.1f} | {c.peak_rss_mib:.1f} | {c.traced_mib:.3f} | {c.traced_peak_mib:.3f} |")
    lines += ["", "| check | value |", "| --- | --- |",
              f"| yaw_rad in [-pi, pi) | {run.yaw_in_range} |",
              f"| heading in [0, 360) | {run.heading_in_range} |",
              f"| max output t_s - input stamp | {run.max_time_error_s * 1e6:.3f} us |",
              f"| max far run (-offset) vs origin run | {run.max_far_minus_origin_m * 1e3:.4f} mm |",
              f"| max error vs reference, origin | {run.max_error_origin_m * 1e3:.3f} mm |",
              f"| max error vs reference, far (-offset) | {run.max_error_far_m * 1e3:.3f} mm |"]
    return "\n".join(lines)

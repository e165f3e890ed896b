"""A tiny, exact synthetic drive for the core's known-answer tests.

Independent of ``rtkdr.sim`` on purpose: the estimator's tests must not share
code with the simulator they are later benchmarked on. The truth is integrated
analytically per step (constant speed and yaw rate within a step), sensors are
read off it with the errors the test asks for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.core.types import Fix, GnssPosition, Imu, WheelSpeed, YawRate
from rtkdr.core.units import STANDARD_GRAVITY_MPS2

G_MPS2 = STANDARD_GRAVITY_MPS2


@dataclass(frozen=True)
class Truth:
    t_s: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    up_m: np.ndarray
    yaw_rad: np.ndarray
    speed_mps: np.ndarray
    yaw_rate_rps: np.ndarray
    slope_rad: np.ndarray


def make_truth(duration_s: float, speed_fn, yaw_rate_fn, slope_fn=lambda t: 0.0, rate_hz: float = 100.0, yaw0_rad: float = 0.3) -> Truth:
    """Integrate speed(t) [m/s], yaw_rate(t) [rad/s], slope(t) [rad] at ``rate_hz``."""
    n = int(duration_s * rate_hz) + 1
    t = np.arange(n) / rate_hz + 1000.0
    v = np.array([speed_fn(x - t[0]) for x in t])
    w = np.array([yaw_rate_fn(x - t[0]) for x in t])
    th = np.array([slope_fn(x - t[0]) for x in t])
    e = np.zeros(n)
    nn = np.zeros(n)
    u = np.zeros(n)
    yaw = np.zeros(n)
    yaw[0] = yaw0_rad
    dt = 1.0 / rate_hz
    for k in range(1, n):
        d = 0.5 * (v[k - 1] + v[k]) * dt
        dyaw = 0.5 * (w[k - 1] + w[k]) * dt
        slope_mid = 0.5 * (th[k - 1] + th[k])
        ym = yaw[k - 1] + 0.5 * dyaw
        d2 = d * math.cos(slope_mid)
        e[k] = e[k - 1] + d2 * math.cos(ym)
        nn[k] = nn[k - 1] + d2 * math.sin(ym)
        u[k] = u[k - 1] + d * math.sin(slope_mid)
        yaw[k] = yaw[k - 1] + dyaw
    return Truth(t, e, nn, u, yaw, v, w, th)


def sensor_samples(
    truth: Truth,
    *,
    yaw_offset_rps: float = 0.0,
    yaw_noise_rps: float = 0.0,
    wheel_scale: float = 1.0,
    mount_pitch_rad: float = 0.0,
    imu: bool = True,
    gnss_rate_hz: float = 10.0,
    gnss_noise_m: float = 0.0,
    gnss_fix: int = Fix.RTK_FIXED,
    gnss_std_m: float = 0.02,
    gnss_gaps: tuple[tuple[float, float], ...] = (),
    gnss_latency_s: float = 0.0,
    antenna_xy_m: tuple[float, float] = (0.0, 0.0),
    reverse_flag: bool = False,
    seed: int = 0,
) -> list:
    """Time-ordered samples: WheelSpeed + YawRate (+ Imu) at the truth rate, GNSS at ``gnss_rate_hz``.

    wheel_scale: measured / true speed; mount_pitch: IMU nose-up relative to the
    vehicle; gnss_gaps: (t0, t1) relative to the start where there is no GNSS;
    gnss_latency_s: fixes stamped this much after their time of validity;
    antenna_xy_m: antenna ahead/left of the reference point; reverse_flag: wheel
    speeds unsigned with a reverse flag instead of negative.
    """
    ax, ay = antenna_xy_m
    rng = np.random.default_rng(seed)
    out: list = []
    t0 = truth.t_s[0]
    rate = 1.0 / (truth.t_s[1] - truth.t_s[0])
    every = max(1, int(round(rate / gnss_rate_hz)))
    acc = np.gradient(truth.speed_mps, truth.t_s)
    pitch_rate = np.gradient(truth.slope_rad, truth.t_s)
    for k, t in enumerate(truth.t_s):
        out.append(YawRate(t, truth.yaw_rate_rps[k] + yaw_offset_rps + yaw_noise_rps * rng.standard_normal()))
        if imu:
            th = truth.slope_rad[k]
            # specific force in the vehicle frame, then seen through the mount pitch
            fx, fz = acc[k] + G_MPS2 * math.sin(th), G_MPS2 * math.cos(th)
            c, s = math.cos(mount_pitch_rad), math.sin(mount_pitch_rad)
            out.append(Imu(t, c * fx + s * fz, math.nan, -s * fx + c * fz, math.nan, -pitch_rate[k], math.nan))
        v = truth.speed_mps[k] * wheel_scale
        out.append(WheelSpeed(t, abs(v), v < 0) if reverse_flag else WheelSpeed(t, v))
        rel = t - t0
        if k % every == 0 and not any(a <= rel <= b for a, b in gnss_gaps):
            ne, nn = (gnss_noise_m * rng.standard_normal(2)) if gnss_noise_m else (0.0, 0.0)
            c, s = math.cos(truth.yaw_rad[k]), math.sin(truth.yaw_rad[k])
            ant_e = truth.east_m[k] + c * ax - s * ay
            ant_n = truth.north_m[k] + s * ax + c * ay
            out.append(GnssPosition(t + gnss_latency_s, ant_e + ne, ant_n + nn, truth.up_m[k], gnss_fix, gnss_std_m))
    out.sort(key=lambda x: x.t_s)  # late-stamped fixes move back into time order (stable)
    return out


def run(engine, samples) -> list:
    """Feed samples; return the StepOutputs (one per speed sample)."""
    steps = []
    for s in samples:
        o = engine.add(s)
        if o is not None:
            steps.append(o)
    return steps

"""The oracle drift of a tunnel or outage (issue 25, point 6): what dead reckoning alone cannot avoid.

Dead reckoning through the segment from the TRUE pose at its entry, with the
simulator's TRUE yaw-rate offset and wheel scale at the entry: everything an
estimator could have learned before the segment is given, and what remains is
what no estimator can know inside it (the offset's random walk, the sensors'
white noise and quantisation). The robustness benchmark bounds an estimator's
drift by ``max(1 % of the length, 1.5 x this)``
(:func:`rtkdr.bench.criteria.drift_limit_pct`), so the gyro walk of a long, slow
tunnel is not blamed on the estimator and an estimator that learned nothing is.

:func:`oracle_drift_m` is the pure part (arrays in, metres out);
:func:`segment_oracle_drift_m` feeds it from a simulated drive: the sensor
tables as written (``SimDrive.tables``), ``truth_sensors`` (offset knots,
scales, latencies) and the exact truth (``SimDrive.truth_at``).
"""

from __future__ import annotations

import math

import numpy as np

from rtkdr.core.units import DEG_TO_RAD
from rtkdr.sim.integrate import dead_reckon

DEG = DEG_TO_RAD
REAR_WHEELS = ("rl", "rr")  # their mean speed is the rear-axle centre's (the reference point) exactly


def oracle_drift_m(t_s: np.ndarray, wheel_speed_mps: np.ndarray, yaw_rate_rps: np.ndarray, *, yaw_offset_rps: float,
                   wheel_scale: float, true_east_m: np.ndarray, true_north_m: np.ndarray, true_yaw_rad: np.ndarray,
                   true_pitch_rad: np.ndarray | None = None) -> float:
    """Largest horizontal distance [m] between dead reckoning and the truth over the samples ``t_s`` (n,) [s].

    Dead reckoning starts at the true pose of the first sample (``true_east_m[0]``,
    ``true_north_m[0]``, ``true_yaw_rad[0]``, grid yaw from east, counter-clockwise)
    and integrates the measured signed wheel speed [m/s] divided by ``wheel_scale``
    (measured = true x scale) and the measured body yaw rate [rad/s] minus
    ``yaw_offset_rps``; ``true_pitch_rad`` (nose up) turns the body rate into a
    heading rate (``/ cos``) and the rolled distance into a horizontal one (``x cos``).
    nan with fewer than 2 samples.
    """
    t = np.asarray(t_s, float)
    if len(t) < 2:
        return math.nan
    pitch = np.zeros(len(t)) if true_pitch_rad is None else np.asarray(true_pitch_rad, float)
    speed = np.asarray(wheel_speed_mps, float) / wheel_scale
    heading_rate = (np.asarray(yaw_rate_rps, float) - yaw_offset_rps) / np.cos(pitch)
    east, north, _ = dead_reckon(t, speed, heading_rate, float(true_east_m[0]), float(true_north_m[0]),
                                 float(true_yaw_rad[0]), slope_rad=pitch)
    return float(np.max(np.hypot(east - np.asarray(true_east_m, float), north - np.asarray(true_north_m, float))))


def _reverse_sign(table) -> np.ndarray:
    return np.where(np.asarray(table.columns["reverse"]) > 0, -1.0, 1.0)


def wheel_speed_series(sim) -> tuple[np.ndarray, np.ndarray, float]:
    """(true sample times [s] absolute, signed rear-axle speed as measured [m/s], its true scale) from wheels.csv.

    Four speeds: the rear wheels, each divided by its own scale, so the returned scale is 1; one vehicle
    speed: the common scale; ticks: the rear counters differenced (wrap undone) over the sample interval.
    """
    tab = sim.tables["wheels.csv"]
    truth = sim.truth_sensors["wheels"]
    t = np.asarray(tab.columns["t_s"], float) - float(truth["latency_s"])
    sign = _reverse_sign(tab)
    form = truth["form"]
    if form == "speed":
        return t, sign * np.abs(np.asarray(tab.columns["speed_mps"], float)), float(truth["scale_factor_common"])
    scales = truth["scale_factor"]
    if form == "four":
        mean = sum(np.abs(np.asarray(tab.columns[f"{w}_mps"], float)) / scales[w] for w in REAR_WHEELS) / len(REAR_WHEELS)
        return t, sign * mean, 1.0
    vehicle = sim.params.vehicle
    ticks_per_m = vehicle.ticks_per_rev / vehicle.wheel_circumference_m
    modulus = 2 ** vehicle.tick_counter_bits
    dist = 0.0
    for w in REAR_WHEELS:
        steps = np.diff(np.asarray(tab.columns[f"{w}_ticks"], np.int64)) % modulus
        dist = dist + np.concatenate([[0.0], np.cumsum(steps)]) / ticks_per_m / scales[w]
    dist = dist / len(REAR_WHEELS)
    return t, sign * np.abs(np.gradient(dist, t)), 1.0


def segment_oracle_drift_m(sim, t_start_s: float, t_end_s: float) -> float:
    """:func:`oracle_drift_m` over [t_start_s, t_end_s] (absolute true time) of a :class:`rtkdr.sim.SimDrive`.

    The grid: the entry, the yaw-rate samples inside (at their true times), the exit; the wheel speed
    interpolated onto it. The offset is the true one at the entry (its walk inside stays unknown).
    """
    yaw_tab = sim.tables["yaw_rate.csv"]
    yaw_truth = sim.truth_sensors["yaw_rate"]
    t_yaw = np.asarray(yaw_tab.columns["t_s"], float) - float(yaw_truth["latency_s"])
    inside = (t_yaw > t_start_s) & (t_yaw < t_end_s)
    grid = np.r_[t_start_s, t_yaw[inside], t_end_s]
    if not t_end_s > t_start_s or grid[0] < t_yaw[0] or grid[-1] > t_yaw[-1]:
        return math.nan
    yaw_rps = np.interp(grid, t_yaw, np.asarray(yaw_tab.columns["yaw_rate_dps"], float)) * DEG
    t_wheel, speed, scale = wheel_speed_series(sim)
    offset_dps = float(np.interp(t_start_s, yaw_truth["offset_knots_t_s"], yaw_truth["offset_knots_dps"]))
    truth = sim.truth_at(grid)
    return oracle_drift_m(grid, np.interp(grid, t_wheel, speed), yaw_rps, yaw_offset_rps=offset_dps * DEG,
                          wheel_scale=scale, true_east_m=truth.east_m, true_north_m=truth.north_m,
                          true_yaw_rad=truth.yaw_rad, true_pitch_rad=truth.pitch_rad)

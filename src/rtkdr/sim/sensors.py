"""Vehicle sensors seen from the truth: wheel speeds / ticks, yaw rate, IMU.

Every sensor samples the exact truth (:func:`rtkdr.sim.trajectory.truth_at`)
at its own true instants ``t_k = k / rate_hz`` (relative drive time) and
stamps the sample ``t_s = start + t_k + latency_s``: a positive latency
means the value written at ``t_s`` describes the car ``latency_s`` earlier.

Wheels (reference point = rear-axle centre, body speed ``u``, body yaw rate
``r``, track ``T``, wheelbase ``L``; wheel y = +T/2 left, -T/2 right)::

    rear   v_rl = u - r T/2            v_rr = u + r T/2
    front  v_f  = sign(u) sqrt((u - r y)^2 + (r L)^2)   (front wheels follow their own radius)
    measured = |v| * (1 + e_wheel) + noise, quantised; sign(u) applied if ``signed``

with ``1 + e_wheel = (1 + scale_error) * (1 + spread_wheel)``. Noise is only
added while the wheel turns (a stopped wheel reads exactly 0). Ticks count
``floor(distance * (1 + e_wheel) * ticks_per_rev / circumference)`` modulo
``2**tick_counter_bits``; they count up in reverse too (the sensor cannot
tell the direction; the ``reverse`` column can).

Yaw rate: ``r + offset(t) + noise``, quantised, clipped at +/- saturation.
``offset(t)`` is a random walk drawn at knots every ``drift_knot_s`` and
linearly interpolated (so the knots in truth_sensors.json give it exactly).

IMU (mount pitched NOSE-UP by ``mu`` relative to the body)::

    acc_x  =  f_x cos(mu) + f_z sin(mu)     gyro_x =  p cos(mu) + r sin(mu)
    acc_y  =  f_y                           gyro_y =  q
    acc_z  = -f_x sin(mu) + f_z cos(mu)     gyro_z = -p sin(mu) + r cos(mu)

so at rest on level ground ``atan2(acc_x, acc_z) = mu``, exactly as the car
itself on an uphill ``mu`` would read. Plus a constant bias per axis, white
noise and (accelerometers) a narrow-band vibration growing with speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.sim.params import SimParams, rng_for
from rtkdr.sim.profile import Motion
from rtkdr.sim.trajectory import Leg, Truth, truth_at

TICK_INTEGRATION_HZ = 1000.0  # wheel distance for the tick counters is integrated on this grid
VIBRATION_TONES = 3  # sinusoids making up the narrow-band vibration
VIBRATION_SPREAD = 0.2  # their frequencies: centre * (1 +/- spread)
WHEELS = ("fl", "fr", "rl", "rr")


@dataclass(frozen=True)
class Table:
    """One CSV file to be: column name -> array (n,), with a printf format per column."""

    name: str
    columns: dict[str, np.ndarray]
    formats: dict[str, str]
    comment: str = ""

    def __len__(self) -> int:
        return len(next(iter(self.columns.values())))


def sample_times(duration_s: float, rate_hz: float) -> np.ndarray:
    """True relative sample instants ``k / rate`` covering [0, duration]."""
    n = int(math.floor(duration_s * rate_hz + 1e-9)) + 1
    return np.arange(n) / rate_hz


def _quantise(x: np.ndarray, quantum: float) -> np.ndarray:
    return np.round(x / quantum) * quantum if quantum > 0 else x


def reverse_flag(t_s: np.ndarray, reverse_spans: list[tuple[float, float]]) -> np.ndarray:
    """1 inside the reverse-gear spans (relative true times), else 0."""
    mask = np.zeros(len(t_s), dtype=bool)
    for a, b in reverse_spans:
        mask |= (t_s >= a) & (t_s < b)
    return mask.astype(int)


def wheel_speeds_true(truth: Truth, track_width_m: float, wheelbase_m: float) -> dict[str, np.ndarray]:
    """Signed true wheel speeds [m/s] (fl, fr, rl, rr) from body speed and yaw rate."""
    u, r = truth.speed_mps, truth.r_rps
    half = 0.5 * track_width_m
    sign = np.where(u < 0, -1.0, 1.0)
    return {
        "fl": sign * np.hypot(u - r * half, r * wheelbase_m),
        "fr": sign * np.hypot(u + r * half, r * wheelbase_m),
        "rl": u - r * half,
        "rr": u + r * half,
    }


def draw_wheel_scales(p: SimParams, seed: int) -> dict[str, float]:
    rng = rng_for(seed, "wheel-scale")
    spread = rng.standard_normal(len(WHEELS)) * p.wheels.scale_spread
    return {w: (1.0 + p.wheels.scale_error) * (1.0 + float(s)) for w, s in zip(WHEELS, spread, strict=True)}


def simulate_wheels(p: SimParams, seed: int, legs: list[Leg], motion: Motion, scales: dict[str, float],
                    reverse_spans: list[tuple[float, float]]) -> Table:
    """wheels.csv in the form ``p.wheels.form``; ``reverse`` = 1 inside ``reverse_spans`` (relative true time)."""
    w = p.wheels
    rng = rng_for(seed, "wheels")
    t_true = sample_times(motion.t_end_s, w.rate_hz)
    truth = truth_at(legs, motion, t_true)
    stamps = p.start_unix_s + t_true + w.latency_s
    reverse = reverse_flag(t_true, reverse_spans)
    cols: dict[str, np.ndarray] = {"t_s": stamps}
    fmts: dict[str, str] = {"t_s": "%.6f"}
    if w.form == "speed":
        common = 1.0 + w.scale_error
        true_mag = np.abs(truth.speed_mps)
        meas = true_mag * common + np.where(true_mag > 0, rng.standard_normal(len(t_true)) * w.noise_mps, 0.0)
        meas = _quantise(np.maximum(meas, 0.0), w.quantum_mps)
        cols["speed_mps"] = np.where(truth.speed_mps < 0, -meas, meas) if w.signed else meas
        fmts["speed_mps"] = "%.6f"
    elif w.form == "four":
        true = wheel_speeds_true(truth, p.vehicle.track_width_m, p.vehicle.wheelbase_m)
        noise = rng.standard_normal((len(WHEELS), len(t_true))) * w.noise_mps
        for i, name in enumerate(WHEELS):
            mag = np.abs(true[name])
            meas = mag * scales[name] + np.where(mag > 0, noise[i], 0.0)
            meas = _quantise(np.maximum(meas, 0.0), w.quantum_mps)
            cols[f"{name}_mps"] = np.where(true[name] < 0, -meas, meas) if w.signed else meas
            fmts[f"{name}_mps"] = "%.6f"
    elif w.form == "ticks":
        cols.update(_ticks(p, legs, motion, t_true, scales))
        fmts.update({f"{n}_ticks": "%d" for n in WHEELS})
    else:
        raise ValueError(f"wheels.form must be 'four', 'speed' or 'ticks', not {w.form!r}")
    cols["reverse"] = reverse
    fmts["reverse"] = "%d"
    return Table("wheels.csv", cols, fmts)


def _ticks(p: SimParams, legs: list[Leg], motion: Motion, t_true: np.ndarray, scales: dict[str, float]) -> dict[str, np.ndarray]:
    """Cumulative, wrapping pulse counters at the sample instants."""
    t_fine = np.arange(int(math.ceil(motion.t_end_s * TICK_INTEGRATION_HZ)) + 1) / TICK_INTEGRATION_HZ
    t_fine[-1] = max(t_fine[-1], t_true[-1])
    fine = truth_at(legs, motion, t_fine)
    true = wheel_speeds_true(fine, p.vehicle.track_width_m, p.vehicle.wheelbase_m)
    ticks_per_m = p.vehicle.ticks_per_rev / p.vehicle.wheel_circumference_m
    modulus = 2 ** p.vehicle.tick_counter_bits
    out = {}
    for name in WHEELS:
        mag = np.abs(true[name])
        dist = np.concatenate([[0.0], np.cumsum(0.5 * (mag[1:] + mag[:-1]) * np.diff(t_fine))])
        at = np.interp(t_true, t_fine, dist)
        out[f"{name}_ticks"] = np.floor(at * scales[name] * ticks_per_m).astype(np.int64) % modulus
    return out


def draw_yaw_offset(p: SimParams, seed: int, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Offset random-walk knots: (relative true times (m,), offset [deg/s] (m,))."""
    y = p.yaw
    rng = rng_for(seed, "yaw-offset")
    knots_t = np.arange(int(math.ceil(duration_s / y.drift_knot_s)) + 2) * y.drift_knot_s
    steps = rng.standard_normal(len(knots_t) - 1) * y.drift_rw_dps_per_sqrt_s * math.sqrt(y.drift_knot_s)
    return knots_t, y.offset_dps + np.concatenate([[0.0], np.cumsum(steps)])


def simulate_yaw_rate(p: SimParams, seed: int, legs: list[Leg], motion: Motion, knots: tuple[np.ndarray, np.ndarray]) -> Table:
    """yaw_rate.csv: body z rate + drifting offset + noise, quantised and saturated [deg/s]."""
    y = p.yaw
    rng = rng_for(seed, "yaw")
    t_true = sample_times(motion.t_end_s, y.rate_hz)
    truth = truth_at(legs, motion, t_true)
    offset_dps = np.interp(t_true, knots[0], knots[1])
    meas = np.degrees(truth.r_rps) + offset_dps + rng.standard_normal(len(t_true)) * y.noise_dps
    meas = np.clip(_quantise(meas, y.quantum_dps), -y.saturation_dps, y.saturation_dps)
    return Table("yaw_rate.csv", {"t_s": p.start_unix_s + t_true + y.latency_s, "yaw_rate_dps": meas},
                 {"t_s": "%.6f", "yaw_rate_dps": "%.6f"})


def draw_imu_bias(p: SimParams, seed: int) -> dict[str, float]:
    rng = rng_for(seed, "imu-bias")
    acc = rng.uniform(-1.0, 1.0, 3) * p.imu.acc_bias_max_mps2
    gyro = rng.uniform(-1.0, 1.0, 3) * p.imu.gyro_bias_max_dps
    return {
        "acc_x_mps2": float(acc[0]), "acc_y_mps2": float(acc[1]), "acc_z_mps2": float(acc[2]),
        "gyro_x_dps": float(gyro[0]), "gyro_y_dps": float(gyro[1]), "gyro_z_dps": float(gyro[2]),
    }


def _vibration(rng: np.random.Generator, t: np.ndarray, speed_factor: np.ndarray, std: float, centre_hz: float) -> np.ndarray:
    """Narrow-band vibration: a few random-phase tones near ``centre_hz`` with total std ``std`` at full amplitude."""
    freqs = centre_hz * (1.0 + rng.uniform(-VIBRATION_SPREAD, VIBRATION_SPREAD, VIBRATION_TONES))
    phases = rng.uniform(0.0, 2.0 * math.pi, VIBRATION_TONES)
    amplitude = std * math.sqrt(2.0 / VIBRATION_TONES)  # each tone's variance is A^2 / 2
    tones = np.sin(2.0 * math.pi * freqs[:, None] * t[None, :] + phases[:, None]).sum(axis=0)
    return amplitude * speed_factor * tones


def simulate_imu(p: SimParams, seed: int, legs: list[Leg], motion: Motion, bias: dict[str, float]) -> Table:
    """imu.csv: specific force and rates through the mount pitch, with bias, noise, vibration."""
    im = p.imu
    rng = rng_for(seed, "imu")
    t_true = sample_times(motion.t_end_s, im.rate_hz)
    tr = truth_at(legs, motion, t_true)
    mu = math.radians(im.mount_pitch_deg)
    cm, sm = math.cos(mu), math.sin(mu)
    ideal = {
        "acc_x_mps2": tr.f_x_mps2 * cm + tr.f_z_mps2 * sm,
        "acc_y_mps2": tr.f_y_mps2,
        "acc_z_mps2": -tr.f_x_mps2 * sm + tr.f_z_mps2 * cm,
        "gyro_x_dps": np.degrees(tr.p_rps * cm + tr.r_rps * sm),
        "gyro_y_dps": np.degrees(tr.q_rps),
        "gyro_z_dps": np.degrees(-tr.p_rps * sm + tr.r_rps * cm),
    }
    speed_factor = np.minimum(1.0, np.abs(tr.speed_mps) / im.vibration_full_speed_mps) if im.vibration_full_speed_mps > 0 else 1.0
    names = list(ideal) if im.all_axes else ["acc_x_mps2", "acc_z_mps2", "gyro_y_dps"]
    cols: dict[str, np.ndarray] = {"t_s": p.start_unix_s + t_true + im.latency_s}
    fmts: dict[str, str] = {"t_s": "%.6f"}
    # Draw every axis' noise (in a fixed order) even if not written, so all_axes does not reshuffle the others.
    for name, value in ideal.items():
        is_acc = name.startswith("acc")
        noise = rng.standard_normal(len(t_true)) * (im.acc_noise_mps2 if is_acc else im.gyro_noise_dps)
        vib = _vibration(rng, t_true, speed_factor, im.vibration_mps2, im.vibration_hz) if is_acc else 0.0
        if name in names:
            cols[name] = value + bias[name] + noise + vib
            fmts[name] = "%.6f"
    return Table("imu.csv", cols, fmts)

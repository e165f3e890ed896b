"""The drive's streams as arrays for the convention checks: GNSS chords, the speed and yaw-rate series.

Everything here is SI (s, m, m/s, rad, rad/s) and shape (n,); nothing is filtered
beyond what the checks need (moving chords, finite values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.core.types import Fix, WheelSpeed, WheelSpeeds, WheelTicks

MIN_MOVING_MPS = 3.0  # slower chords: position noise dominates the course
CHORD_S = 1.0  # a chord spans at least this long (over one 10 Hz epoch the noise would dominate)
MAX_GAP_S = 1.5  # fixes further apart give no chord
GRID_HZ = 10.0  # the common grid rate-based comparisons resample to


@dataclass(frozen=True)
class Chords:
    """GNSS chords of a moving car: each from a fix to the first fix CHORD_S later (no gap between).

    t0_s, t1_s: chord ends [s]; t_mid_s: midpoint [s]; speed_mps: chord length / duration;
    course_rad: grid azimuth of the chord (clockwise from grid north) [rad]; length_m: chord length [m].
    """

    t0_s: np.ndarray
    t1_s: np.ndarray
    t_mid_s: np.ndarray
    speed_mps: np.ndarray
    course_rad: np.ndarray
    length_m: np.ndarray


@dataclass(frozen=True)
class GnssArrays:
    """The fixes with a position (fix != 0) in the drive's plane: t_s [s], east_m, north_m [m], speed_mps (the
    receiver's, nan where absent)."""

    t_s: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    speed_mps: np.ndarray


def gnss_arrays(drive) -> GnssArrays | None:
    """The drive's fixes in a transverse Mercator plane centred on them (None: fewer than two)."""
    from rtkdr.io.projection import Plane, fix_latlon

    fixes = [g for g in drive.gnss if g.fix != Fix.NONE and math.isfinite(g.lat_deg) and math.isfinite(g.lon_deg)]
    if len(fixes) < 2:
        return None
    lat, lon = fix_latlon(fixes)
    e, n = Plane.for_drive("tm", lat, lon).to_grid(lat, lon)
    return GnssArrays(t_s=np.array([g.t_s for g in fixes]), east_m=e, north_m=n, speed_mps=np.array([g.speed_mps for g in fixes]))


def chords(g: GnssArrays, span_s: float = CHORD_S, min_speed_mps: float = MIN_MOVING_MPS) -> Chords:
    """The moving chords of the fixes (see :class:`Chords`)."""
    t, e, n = g.t_s, g.east_m, g.north_m
    j = np.searchsorted(t, t + span_s, side="left")
    i = np.flatnonzero(j < len(t))
    j = j[i]
    gaps = np.concatenate([[0], np.cumsum(np.diff(t) > MAX_GAP_S)])
    dt = t[j] - t[i]
    de, dn = e[j] - e[i], n[j] - n[i]
    length = np.hypot(de, dn)
    ok = (gaps[j] == gaps[i]) & (dt > 0) & (dt <= span_s + MAX_GAP_S)
    speed = np.where(ok, length / np.where(dt > 0, dt, 1.0), 0.0)
    ok &= speed >= min_speed_mps
    i, j = i[ok], j[ok]
    return Chords(t0_s=t[i], t1_s=t[j], t_mid_s=0.5 * (t[i] + t[j]), speed_mps=speed[ok],
                  course_rad=np.arctan2(de[ok], dn[ok]), length_m=length[ok])


def vehicle_speed(drive) -> tuple[np.ndarray, np.ndarray, str]:
    """(t_s, speed_mps, form) of the wheel stream as the estimator would take it (rear-axle mean of four wheels;
    ticks through drive.toml's tick geometry, empty arrays when it is missing). form: speed | four | ticks | none."""
    w = drive.wheels
    if not w:
        return np.empty(0), np.empty(0), "none"
    t = np.array([s.t_s for s in w])
    first = w[0]
    if isinstance(first, WheelSpeeds):
        return t, 0.5 * (np.array([s.rl_mps for s in w]) + np.array([s.rr_mps for s in w])), "four"
    if isinstance(first, WheelSpeed):
        return t, np.array([s.speed_mps for s in w]), "speed"
    assert isinstance(first, WheelTicks)
    vehicle = drive.config.get("vehicle", {})
    tpr, circ = float(vehicle.get("ticks_per_rev", 0.0)), float(vehicle.get("wheel_circumference_m", 0.0))
    if tpr <= 0 or circ <= 0 or len(w) < 3:
        return np.empty(0), np.empty(0), "ticks"
    wrap = float(vehicle.get("ticks_wrap", 0.0))

    def steps(counter: np.ndarray) -> np.ndarray:
        d = np.diff(counter)
        return np.mod(d + 0.5 * wrap, wrap) - 0.5 * wrap if wrap > 0 else d

    # each counter unwrapped before the mean: the mean of two counters, one just wrapped, jumps by half the wrap
    d = 0.5 * (steps(np.array([s.rl_ticks for s in w], dtype=float)) + steps(np.array([s.rr_ticks for s in w], dtype=float)))
    dist = np.concatenate([[0.0], np.cumsum(np.abs(d))]) * circ / tpr
    # speed over ~0.2 s: one tick is centimetres, a per-sample speed would be all quantisation
    k = max(1, int(round(0.2 / max(np.median(np.diff(t)), 1e-6))))
    k = min(k, len(t) - 1)
    v = np.full(len(t), np.nan)
    v[k:] = (dist[k:] - dist[:-k]) / np.maximum(t[k:] - t[:-k], 1e-9)
    return t, v, "ticks"


def yaw_sensor(drive) -> tuple[np.ndarray, np.ndarray, str]:
    """(t_s, yaw_rate_rps, name) of the yaw-rate source: the ESC sensor, else the IMU's gyro_z (empty arrays: none)."""
    if drive.yaw_rate:
        return np.array([s.t_s for s in drive.yaw_rate]), np.array([s.yaw_rate_rps for s in drive.yaw_rate]), "yaw_rate"
    t, gz = imu_column(drive, "gyro_z_rps")
    return t, gz, "gyro_z" if len(t) else "none"


def imu_column(drive, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, values) of one IMU field where it is finite (empty arrays: the column is absent)."""
    if not drive.imu:
        return np.empty(0), np.empty(0)
    idx = drive.imu[0]._fields.index(name)
    v = np.array([s[idx] for s in drive.imu], dtype=float)
    ok = np.isfinite(v)
    if not ok.any():
        return np.empty(0), np.empty(0)
    return np.array([s.t_s for s in drive.imu])[ok], v[ok]


def integral(t_s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cumulative trapezoid integral of v over t, 0 at the first sample (nan samples count as 0)."""
    v = np.nan_to_num(v)
    return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t_s))])


def smooth(v: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over n samples (edges shortened)."""
    if n <= 1 or len(v) < n:
        return v
    c = np.cumsum(np.concatenate([[0.0], v]))
    out = np.empty_like(v)
    half = n // 2
    lo = np.clip(np.arange(len(v)) - half, 0, len(v))
    hi = np.clip(np.arange(len(v)) + n - half, 0, len(v))
    out[:] = (c[hi] - c[lo]) / (hi - lo)
    return out


def on_grid(t_s: np.ndarray, v: np.ndarray, grid_s: np.ndarray, max_gap_s: float = 1.0) -> np.ndarray:
    """v interpolated onto grid_s; nan outside the samples' span and across gaps longer than max_gap_s."""
    out = np.interp(grid_s, t_s, v, left=np.nan, right=np.nan)
    k = np.clip(np.searchsorted(t_s, grid_s), 1, len(t_s) - 1)
    out[(t_s[k] - t_s[k - 1]) > max_gap_s] = np.nan
    return out


def common_grid(*times: np.ndarray) -> np.ndarray:
    """A GRID_HZ time grid over the span every series covers (empty when they do not overlap)."""
    if any(len(t) < 2 for t in times):
        return np.empty(0)
    t0, t1 = max(t[0] for t in times), min(t[-1] for t in times)
    if not t1 > t0:
        return np.empty(0)
    return np.arange(t0, t1, 1.0 / GRID_HZ)

"""Paper 3.5: GPS-DR fusion (heading blending, position blending) and the DR error estimate."""

from __future__ import annotations

import math
from typing import Final

_hypot: Final = math.hypot  # a static: compiled, math.hypot is looked up in the module at every call


def heading_blend_ratio(
    since_update_s: float, since_update_m: float, time_const_s: float, dist_const_m: float, min_ratio: float, max_ratio: float
) -> float:
    """3.5.1: weight of a stable GPS heading, from the time and distance since the last update.

    ratio = t / T + d / D, clipped to [min_ratio, max_ratio]: the longer DR has run
    alone, the more its heading has drifted and the more the GPS heading counts;
    at a steady GNSS rate it is a low-pass of the GPS heading.
    """
    r = since_update_s / time_const_s + since_update_m / dist_const_m
    return min_ratio if r < min_ratio else max_ratio if r > max_ratio else r


def blended_heading_std_rad(dr_std_rad: float, gps_std_rad: float, ratio: float) -> float:
    """Error of (1 - r) * DR heading + r * GPS heading, the two errors independent [rad]."""
    return _hypot((1.0 - ratio) * dr_std_rad, ratio * gps_std_rad)


def correction_speed_mps(correction_m: float, blend_time_s: float, min_mps: float, max_mps: float) -> float:
    """3.5.2: linear convergence speed, set by the distance to the GPS position [m/s].

    |c| / blend_time, clipped: small corrections close in ~blend_time, large ones
    at most ``max_mps``, which bounds every output step (no jumps).
    """
    v = correction_m / blend_time_s
    return min_mps if v < min_mps else max_mps if v > max_mps else v


def correction_step(corr_east_m: float, corr_north_m: float, speed_mps: float, dt_s: float,
                    max_step_m: float = math.inf) -> tuple[float, float]:
    """The part of the remaining correction applied in one step of ``dt_s``: (d_east_m, d_north_m).

    At most ``max_step_m`` per step, whatever the speed-sensor rate (5 Hz CAN: 0.2 s steps)."""
    remaining = _hypot(corr_east_m, corr_north_m)
    step = speed_mps * dt_s
    if step > max_step_m:
        step = max_step_m
    if remaining <= step or remaining == 0.0:
        return corr_east_m, corr_north_m
    k = step / remaining
    return corr_east_m * k, corr_north_m * k


def grow_h_std_m(h_std_m: float, dist_2d_m: float, heading_std_rad: float, distance_error_frac: float) -> float:
    """3.5.3 (Fig. 8): position error grows with distance and with the heading error [m].

    Each metre adds ``distance_error_frac`` (along-track, residual scale error)
    plus sin(heading_std) (cross-track); added linearly, a conservative bound for
    errors that are correlated along a drive.
    """
    return h_std_m + abs(dist_2d_m) * (distance_error_frac + math.sin(min(heading_std_rad, math.pi / 2)))

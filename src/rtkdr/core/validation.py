"""Paper 3.3: GPS heading from a curve fit, and GPS validation against interval DR."""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from rtkdr.core.dr import Increment, replay_increments


class HeadingFit(NamedTuple):
    """Tangent of the quadratic fitted through the fixes, at the middle fix.

    course_rad: grid direction of travel (from grid east, counter-clockwise);
    speed_mps: fitted speed; span_m: distance between the first and last fitted points.
    """

    course_rad: float
    speed_mps: float
    span_m: float


def _quadratic_slope_at_zero(tau: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares y = c0 + c1 tau + c2 tau^2; returns c1 (the derivative at tau = 0).

    Solved from the 3x3 normal equations by Cramer's rule, in plain floats (it
    runs at every GNSS epoch; numpy.polyfit costs more than the rest of the step).
    """
    s0 = float(len(tau))
    s1 = s2 = s3 = s4 = b0 = b1 = b2 = 0.0
    for ti, yi in zip(tau, y):
        t2 = ti * ti
        s1 += ti
        s2 += t2
        s3 += t2 * ti
        s4 += t2 * t2
        b0 += yi
        b1 += yi * ti
        b2 += yi * t2
    det = s0 * (s2 * s4 - s3 * s3) - s1 * (s1 * s4 - s3 * s2) + s2 * (s1 * s3 - s2 * s2)
    if det == 0.0:
        return math.nan
    det1 = s0 * (b1 * s4 - s3 * b2) - b0 * (s1 * s4 - s3 * s2) + s2 * (s1 * b2 - b1 * s2)
    return det1 / det


def fit_heading(t_s: Sequence[float], east_m: Sequence[float], north_m: Sequence[float]) -> HeadingFit:
    """3.3 step 1 (Fig. 3): heading at the middle of an odd number of fixes (5 in the paper).

    Fits east(t) and north(t) with quadratics in time centred on the middle fix
    and returns the tangent there: the heading lags the newest fix by half the
    window (two epochs for five fixes). Inputs: equal-length sequences, t in s,
    positions in the plane [m].
    """
    mid = len(t_s) // 2
    tau = [t - t_s[mid] for t in t_s]
    e0, n0 = east_m[mid], north_m[mid]
    ve = _quadratic_slope_at_zero(tau, [e - e0 for e in east_m])
    vn = _quadratic_slope_at_zero(tau, [n - n0 for n in north_m])
    return HeadingFit(math.atan2(vn, ve), math.hypot(ve, vn), math.hypot(east_m[-1] - east_m[0], north_m[-1] - north_m[0]))


def interval_dr_error_m(
    base_east_m: float,
    base_north_m: float,
    base_yaw_rad: float,
    increments: list[Increment],
    gnss_east_m: float,
    gnss_north_m: float,
) -> float:
    """Eq. (4): distance between the interval-DR position replayed from a past
    GNSS epoch's position and heading (Fig. 4) and the current GNSS fix [m]."""
    e, n, _ = replay_increments(base_east_m, base_north_m, base_yaw_rad, increments)
    return math.hypot(e - gnss_east_m, n - gnss_north_m)


def trusted(errors_m: Sequence[float], thresholds_m: Sequence[float], needed: int) -> bool:
    """3.3 step 5: GNSS is trusted when the last ``needed`` errors are all under their thresholds."""
    if len(errors_m) < needed:
        return False
    recent = list(zip(errors_m, thresholds_m))[-needed:]
    return all(err < thr for err, thr in recent)  # nan compares False: an unvalidated epoch breaks trust

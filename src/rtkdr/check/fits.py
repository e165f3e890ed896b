"""The fits the convention checks share: a rate sensor against the GNSS course, or against another rate sensor,
and the classification of the slope found among the known unit and sign mistakes."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.check.report import Confidence
from rtkdr.core.angles import wrap_pi
from rtkdr.core.units import DEG_TO_RAD, RAD_TO_DEG
from rtkdr.check.signals import MAX_GAP_S, Chords, common_grid, integral, on_grid, smooth

WINDOW_S = 2.0  # course change over this long, against the sensor's integral over the same window
RAD_PER_DEG = DEG_TO_RAD
DEG_PER_RAD = RAD_TO_DEG

# a yaw-rate source (or gyro) read as deg/s: the slope of (sensor's integral) on (GNSS course change) it gives
# when the file holds what the name says
RATE_CANDIDATES: tuple[tuple[float, str], ...] = (
    (1.0, "consistent"),
    (-1.0, "sign flipped"),
    (RAD_PER_DEG, "holds rad/s (read as deg/s)"),
    (-RAD_PER_DEG, "holds rad/s (read as deg/s), sign flipped"),
    (DEG_PER_RAD, "57.3x too large (deg/s read as rad/s?)"),
    (-DEG_PER_RAD, "57.3x too large (deg/s read as rad/s?), sign flipped"),
)
RATE_MATCH = 0.25
MIN_SLOPE = 0.7 * RAD_PER_DEG  # the smallest slope a hypothesis may have (the rad/s-in-deg/s mistake's is 1/57.3)  # |slope / candidate - 1| within this is that candidate


@dataclass(frozen=True)
class Fit:
    """y = slope * x + offset * dt: n points kept (of n_all), r the correlation of x with y - offset*dt, spread_x
    the standard deviation of x (the excitation: too little turning and nothing is observable)."""

    slope: float
    offset: float
    r: float
    n: int
    n_all: int
    spread_x: float
    n_rival: int = 0  # the most points any clearly different slope (x1.5 away, or the other sign) gathers

    @classmethod
    def none(cls, n_all: int = 0) -> "Fit":
        return cls(math.nan, math.nan, math.nan, 0, n_all, 0.0)


def robust_fit(x: np.ndarray, y: np.ndarray, dt: np.ndarray | None = None, min_x: float = 0.0) -> Fit:
    """y = slope * x + offset * dt (dt: ones for an intercept), voted for by the lively points (|x| >= min_x
    and in the top quarter of |x|) and fitted on the points that agree with the winning slope.

    Most windows are straight road, and in a street canyon half of the turns the GNSS course shows are
    reflections the sensor never saw: a least-squares line, or a median of ratios, follows them. Each lively
    point's ratio is a hypothesis; the one most others agree with (within 3 noise sigmas or 10 %) wins.
    Slopes under MIN_SLOPE are no hypothesis: a sensor that does not see the turns is "no correlation".
    n: points agreeing among the n_all lively ones; spread_x: std of x over them.
    """
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    dt = np.ones_like(x) if dt is None else dt[ok]
    if len(x) < 8:
        return Fit.none(len(x))
    ax = np.abs(x)
    quiet = ax <= np.quantile(ax, 0.25)
    lively = ax >= max(float(np.quantile(ax, 0.75)), min_x, 1e-12)
    b0 = float(np.median(y[quiet] / dt[quiet]))
    noise = max(1.4826 * float(np.median(np.abs(y[quiet] - b0 * dt[quiet]))), 1e-12)
    xl, yl = x[lively], y[lively] - b0 * dt[lively]
    if len(xl) < 3:
        return Fit.none(int(lively.sum()))
    ratios = yl / xl
    hyp = ratios[np.abs(ratios) >= MIN_SLOPE]
    if len(hyp) > 300:
        hyp = hyp[np.linspace(0, len(hyp) - 1, 300).astype(int)]
    if len(hyp) == 0:
        return Fit(0.0, b0, 0.0, 0, len(xl), 0.0)

    def agree(s: float, xx: np.ndarray, yy: np.ndarray) -> np.ndarray:
        # a point votes for s only where s predicts a turn the noise cannot hide: else a window the sensor
        # saw nothing in (a reflection) would vote for every small slope
        pred = np.abs(s * xx)
        return (np.abs(yy - s * xx) <= np.maximum(3.0 * noise, 0.1 * pred)) & (pred > 3.0 * noise)

    votes = np.array([agree(s, xl, yl).sum() for s in hyp])
    s0 = float(np.median(hyp[votes == votes.max()]))
    far = (hyp * s0 <= 0) | (np.abs(np.log(np.abs(hyp / s0))) > math.log(1.5))
    rival = int(votes[far].max()) if far.any() else 0
    a = np.column_stack([x, dt])
    keep = (lively & agree(s0, x, y - b0 * dt)) | (quiet & (np.abs(y - b0 * dt - s0 * x) <= 4.0 * noise))
    if (keep & lively).sum() < 3:
        return Fit(s0, b0, 0.0, int((keep & lively).sum()), len(xl), 0.0)
    slope, offset = np.linalg.lstsq(a[keep], y[keep], rcond=None)[0]
    xs, ys = x[keep], (y - offset * dt)[keep]
    r = float(np.corrcoef(xs, ys)[0, 1]) if np.std(xs) > 0 and np.std(ys) > 0 else math.nan
    return Fit(float(slope), float(offset), r, int((keep & lively).sum()), len(xl), float(np.std(x[keep & lively])), rival)


def course_windows(ch: Chords, window_s: float = WINDOW_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Non-overlapping windows of continuous motion: (t_start_s, t_end_s, yaw change [rad], counter-clockwise
    positive, i.e. minus the course change)."""
    t = ch.t_mid_s
    if len(t) < 2:
        return np.empty(0), np.empty(0), np.empty(0)
    j = np.searchsorted(t, t + window_s)
    gaps = np.concatenate([[0], np.cumsum(np.diff(t) > MAX_GAP_S)])
    starts, ends = [], []
    last_end = -math.inf
    for i in range(len(t)):
        k = j[i]
        if k >= len(t) or t[i] < last_end:
            continue
        if gaps[k] != gaps[i] or t[k] - t[i] > window_s + MAX_GAP_S:
            continue
        starts.append(i)
        ends.append(k)
        last_end = t[k]
    i, k = np.array(starts, int), np.array(ends, int)
    if len(i) == 0:
        return np.empty(0), np.empty(0), np.empty(0)
    dyaw = -wrap_pi(ch.course_rad[k] - ch.course_rad[i])
    rate = np.abs(dyaw) / (t[k] - t[i])
    # no car turns faster than 1 rad/s, or with more than 9 m/s^2 sideways: such a window is a reflected fix
    ok = (rate <= 1.0) & (rate * np.minimum(ch.speed_mps[i], ch.speed_mps[k]) <= 9.0)
    return t[i][ok], t[k][ok], dyaw[ok]


def rate_vs_course(windows: tuple[np.ndarray, np.ndarray, np.ndarray], t_s: np.ndarray, rate_rps: np.ndarray) -> Fit:
    """Fit the rate sensor's integral over each window on the GNSS yaw change (slope +1 when it is right)."""
    ta, tb, dyaw = windows
    if len(t_s) < 2 or len(ta) == 0:
        return Fit.none()
    inside = (ta >= t_s[0]) & (tb <= t_s[-1])
    ta, tb, dyaw = ta[inside], tb[inside], dyaw[inside]
    if len(ta) == 0:
        return Fit.none()
    cum = integral(t_s, rate_rps)
    gap = np.diff(t_s) > 1.0  # a sensor gap in a window: its integral is not the window's turn
    gaps = np.concatenate([[0], np.cumsum(gap)])
    ia, ib = np.searchsorted(t_s, ta), np.searchsorted(t_s, tb)
    whole = gaps[np.clip(ib, 0, len(t_s) - 1)] == gaps[np.clip(ia, 0, len(t_s) - 1)]
    turn = np.interp(tb, t_s, cum) - np.interp(ta, t_s, cum)
    return robust_fit(dyaw[whole], turn[whole], (tb - ta)[whole], min_x=math.radians(3.0))


def rate_vs_rate(t_ref: np.ndarray, ref: np.ndarray, t_s: np.ndarray, rate: np.ndarray) -> Fit:
    """Fit one rate sensor on another (both [rad/s]) on a common 10 Hz grid, 0.5 s averages, with an intercept."""
    grid = common_grid(t_ref, t_s)
    if len(grid) < 50:
        return Fit.none()
    x = smooth(on_grid(t_ref, ref, grid), 5)
    y = smooth(on_grid(t_s, rate, grid), 5)
    return robust_fit(x, y, min_x=math.radians(0.3))


def classify_rate(fit: Fit, min_spread_rad: float, candidates=RATE_CANDIDATES) -> tuple[float | None, str, Confidence]:
    """(candidate slope or None, its description, confidence) of a fit. None with HIGH: a clear slope that is
    none of the known mistakes."""
    if not math.isfinite(fit.slope) or not math.isfinite(fit.r) or fit.n < 5:
        return None, "too few windows", Confidence.UNDECIDED
    share = fit.n / max(fit.n_all, 1)
    clear = fit.n >= 3 * fit.n_rival  # reflections agree with no one slope; a second real slope would
    strong = clear and fit.n >= 6 and share >= 0.25 and fit.spread_x >= min_spread_rad and abs(fit.r) >= 0.95
    fair = fit.n >= 2 * fit.n_rival and fit.n >= 5 and share >= 0.2 and fit.spread_x >= 0.5 * min_spread_rad
    if not fair:
        return None, "no correlation", Confidence.UNDECIDED
    best = min(candidates, key=lambda c: abs(math.log(abs(fit.slope) / abs(c[0]))) if fit.slope * c[0] > 0 else math.inf)
    if fit.slope * best[0] > 0 and abs(fit.slope / best[0] - 1.0) <= RATE_MATCH:
        return best[0], best[1], Confidence.HIGH if strong else Confidence.LOW
    return None, f"slope {fit.slope:+.3g} is none of the known mistakes", Confidence.HIGH if strong else Confidence.LOW

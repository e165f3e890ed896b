"""The robustness benchmark's per-run criteria (issue 11, point 9; v2: issue 25, point 6), as small pure functions.

Every function takes per-epoch arrays of shape (n,) on the reference's time
grid (``t_s`` [s], absolute), errors in metres in the evaluation plane (as
:func:`rtkdr.eval.metrics.error_series` gives them: nan where a track has no
position), and returns plain floats. :func:`score` turns a value into a
:class:`Score` against the criterion's limit. Nothing here does I/O.

Where the issue's sentence leaves a choice open, the choice is written next to
the constant that makes it; docs/benchmarks.md gives every criterion with its reason.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from enum import StrEnum

import numpy as np


class Criterion(StrEnum):
    """The issue's per-cell criteria, in table order."""

    COVERAGE = "coverage"
    INIT = "init"
    LATERAL = "lateral"
    LATERAL_TAIL = "lateral tail"  # dgps-1hz: p95 <= GNSS-only p95; lying-multipath: max <= 3 m
    DIVERGENCE = "divergence"
    DRIFT = "drift"
    RECOVERY = "recovery"
    STEPS = "steps"
    SIGMA = "3sigma"  # h_std honest
    SIGMA_USEFUL = "h_std useful"  # median h_std <= 3 x median horizontal error


MOVING_MPS = 0.5  # reference speed above which the car counts as moving
INIT_WITHIN_S = 30.0  # initialised within this long of moving with usable fixes
COVERAGE_MIN = 0.99  # share of reference epochs with a position, counted from the init deadline on
DIVERGENCE_FLOOR_M = 10.0  # horizontal max <= max(this, DIVERGENCE_P95_FACTOR x GNSS-only p95) ...
DIVERGENCE_P95_FACTOR = 3.0
RECENT_GNSS_S = 30.0  # ... at epochs with a usable fix in the last this many seconds
DRIFT_PCT_MAX = 1.0  # error growth through a tunnel/outage <= max(this % of its length, ...
DRIFT_ORACLE_FACTOR = 1.5  # ... this x the oracle drift: DR from the true entry pose with the true offset and scale)
# Growth, not absolute error: with metre-level fixes the error entering the tunnel is the receiver's,
# not DR's. Segments shorter than this are skipped: their 1 % is below what one epoch's noise resolves.
DRIFT_MIN_LENGTH_M = 50.0
RECOVERY_DELAY_S = 10.0  # judged from this long after GNSS returns ...
RECOVERY_WINDOW_S = 10.0  # ... over this long
RECOVERY_FACTOR = 2.0  # fused error <= this x the GNSS-only error over the same window
# Centimetre RTK would otherwise demand centimetre re-convergence within 10 s; 2 x 0.1 m is still lane-level.
RECOVERY_FLOOR_M = 0.1
RETURN_GAP_MIN_S = 3.0  # a pause in usable fixes at least this long (and >= RETURN_GAP_INTERVALS
RETURN_GAP_INTERVALS = 2.5  # x the median fix interval) counts as GNSS lost; its end as GNSS returning
STEP_EXCESS_MAX_M = 0.3  # largest output step minus the distance driven in it
WITHIN_3SIGMA_MIN = 0.95
SIGMA_USEFUL_MAX = 3.0  # median h_std / median horizontal error: an h_std 10 x the error is honest and useless


class TailStat(StrEnum):
    """The statistic of |lateral error| a :class:`LateralRule` bounds beyond the mean."""

    P95 = "p95"
    MAX = "max"


@dataclass(frozen=True)
class LateralRule:
    """Per receiver class: fused lateral mean <= ``factor`` x GNSS-only mean + ``offset_m``, and optionally a tail
    bound: the fused ``tail`` statistic <= ``tail_gnss_factor`` x the GNSS-only one (when set) or <= ``tail_max_m``."""

    receiver: str
    factor: float = 1.0
    offset_m: float = 0.0
    tail: TailStat | None = None
    tail_gnss_factor: float | None = None
    tail_max_m: float = math.inf

    def mean_limit_m(self, gnss_mean_m: float) -> float:
        return self.factor * gnss_mean_m + self.offset_m

    def tail_limit_m(self, gnss_tail_m: float) -> float:
        return self.tail_gnss_factor * gnss_tail_m if self.tail_gnss_factor is not None else self.tail_max_m


# RTK: decided at the millimetre by a ratio (1.01 x 1.5 cm), so an additive 2 cm (a tenth of a lane marking's width).
RTK_RULE = LateralRule(receiver="rtk", offset_m=0.02)
# DGPS: almost all slow bias in the simulator (no estimator removes it): never worse than the fixes, on average
# (5 cm: the seed-to-seed noise of a 1 m bias' mean) nor in the tail.
DGPS_RULE = LateralRule(receiver="dgps", offset_m=0.05, tail=TailStat.P95, tail_gnss_factor=1.0)
LATERAL_RULES: dict[str, LateralRule] = {
    "rtk-10hz": RTK_RULE,
    "rtk-5hz-float": RTK_RULE,
    "dgps-1hz": DGPS_RULE,
    "nmea-1hz": DGPS_RULE,  # the dgps-1hz receiver without std columns
    "single-5hz": LateralRule(receiver="single", factor=0.6),  # 5-50 m errors, largely white on real drives
    # lying fixes must be caught: half the fixes' mean, and no lie of more than 3 m (less than a lane) passed on
    "lying-multipath": LateralRule(receiver="lying", factor=0.5, tail=TailStat.MAX, tail_max_m=3.0),
}


def lateral_rule(gnss_profile: str) -> LateralRule:
    """The rule of a GNSS profile name, modifiers (``@0.5hz``, ``+nostd``) ignored; an unknown profile gets the RTK rule."""
    base = re.split(r"[@+]", gnss_profile.strip().lower(), maxsplit=1)[0]
    return LATERAL_RULES.get(base, RTK_RULE)


@dataclass(frozen=True)
class Score:
    """One criterion on one run: ``value`` against ``limit`` (``<=`` or ``>=`` per :data:`HIGHER_IS_BETTER`).

    ``applicable`` is False when the drive has nothing to judge (no tunnel, GNSS
    never lost): such a score passes and shows as ``-``. A nan value on an
    applicable criterion fails.
    """

    criterion: Criterion
    value: float
    limit: float
    passed: bool
    applicable: bool = True
    detail: str = ""


HIGHER_IS_BETTER = {Criterion.COVERAGE: True, Criterion.SIGMA: True}


def score(criterion: Criterion, value: float, limit: float, applicable: bool = True, detail: str = "") -> Score:
    """``value`` against ``limit``: ``>=`` for coverage and 3-sigma share, ``<=`` for the rest; nan fails."""
    if not applicable:
        return Score(criterion=criterion, value=math.nan, limit=limit, passed=True, applicable=False, detail=detail)
    higher = HIGHER_IS_BETTER.get(criterion, False)
    ok = not math.isnan(value) and (value >= limit if higher else value <= limit)
    return Score(criterion=criterion, value=float(value), limit=float(limit), passed=bool(ok), applicable=True, detail=detail)


def margin(s: Score) -> float:
    """How far a score is from failing, comparable across seeds: value/limit (limit/value for >=); 0 when n/a."""
    if not s.applicable:
        return 0.0
    if math.isnan(s.value):
        return math.inf
    if HIGHER_IS_BETTER.get(s.criterion, False):
        return s.limit / s.value if s.value > 0 else math.inf
    return s.value / s.limit if s.limit > 0 else (math.inf if s.value > 0 else 0.0)


def first_usable_motion_s(ref_t_s: np.ndarray, ref_speed_mps: np.ndarray, fix_t_s: np.ndarray,
                          moving_mps: float = MOVING_MPS) -> float:
    """Time [s] of the first usable fix (``fix_t_s``: fix != none) at which the car moves (nan: never)."""
    fix_t_s = np.asarray(fix_t_s, float)
    if len(fix_t_s) == 0 or len(ref_t_s) == 0:
        return math.nan
    moving = np.abs(np.interp(fix_t_s, ref_t_s, ref_speed_mps)) > moving_mps
    return float(fix_t_s[moving][0]) if moving.any() else math.nan


def init_delay_s(track_t_s: np.ndarray, initialised: np.ndarray, t_usable_s: float) -> float:
    """Seconds from ``t_usable_s`` to the first track row with ``initialised`` (mode not ``init``); 0 if earlier, inf if never.

    The track's mode, not its position: while initialising the engine passes the fixes through.
    """
    if math.isnan(t_usable_s):
        return math.nan
    if not initialised.any():
        return math.inf
    return max(0.0, float(track_t_s[initialised][0]) - t_usable_s)


def coverage_from(t_s: np.ndarray, err_m: np.ndarray, t_from_s: float) -> float:
    """Share of epochs at or after ``t_from_s`` with a position (finite ``err_m``); nan if none are that late."""
    after = t_s >= t_from_s
    return float(np.isfinite(err_m[after]).mean()) if after.any() else math.nan


def lateral_means_m(fused_lat_m: np.ndarray, gnss_lat_m: np.ndarray) -> tuple[float, float]:
    """Mean |lateral error| [m] of the fused track and of the GNSS-only baseline on the epochs both cover."""
    both = np.isfinite(fused_lat_m) & np.isfinite(gnss_lat_m)
    if not both.any():
        return math.nan, math.nan
    return float(np.abs(fused_lat_m[both]).mean()), float(np.abs(gnss_lat_m[both]).mean())


def lateral_ratio(fused_mean_m: float, gnss_mean_m: float) -> float:
    """Fused over GNSS-only lateral mean (dimensionless); nan without both, inf over a perfect baseline."""
    if math.isnan(fused_mean_m) or math.isnan(gnss_mean_m):
        return math.nan
    if gnss_mean_m <= 0:
        return 0.0 if fused_mean_m <= 0 else math.inf
    return fused_mean_m / gnss_mean_m


def lateral_tails_m(fused_lat_m: np.ndarray, gnss_lat_m: np.ndarray, stat: TailStat) -> tuple[float, float]:
    """``stat`` (p95 or max) of |lateral error| [m], fused and GNSS-only, on the epochs both cover (nan: none)."""
    both = np.isfinite(fused_lat_m) & np.isfinite(gnss_lat_m)
    if not both.any():
        return math.nan, math.nan
    f, g = np.abs(fused_lat_m[both]), np.abs(gnss_lat_m[both])
    if stat == TailStat.MAX:
        return float(f.max()), float(g.max())
    return float(np.percentile(f, 95)), float(np.percentile(g, 95))


def sigma_usefulness(h_err_m: np.ndarray, h_std_m: np.ndarray) -> float:
    """Median h_std over median horizontal error (dimensionless) on the epochs with both; nan: none, inf: a perfect track."""
    ok = np.isfinite(h_err_m) & np.isfinite(h_std_m)
    if not ok.any():
        return math.nan
    med_err, med_std = float(np.median(h_err_m[ok])), float(np.median(h_std_m[ok]))
    if med_err <= 0:
        return 0.0 if med_std <= 0 else math.inf
    return med_std / med_err


def drift_limit_pct(length_m: float, oracle_drift_m: float) -> float:
    """The drift bound in % of the segment's length: max(1 %, 1.5 x oracle drift / length); 1 % without an oracle."""
    if not length_m > 0:
        return math.nan
    oracle_pct = 100.0 * DRIFT_ORACLE_FACTOR * oracle_drift_m / length_m if math.isfinite(oracle_drift_m) else 0.0
    return max(DRIFT_PCT_MAX, oracle_pct)


def recent_gnss(t_s: np.ndarray, fix_t_s: np.ndarray, window_s: float = RECENT_GNSS_S) -> np.ndarray:
    """Boolean mask (n,): a usable fix at a time in [t - window_s, t]."""
    fix_t_s = np.sort(np.asarray(fix_t_s, float))
    if len(fix_t_s) == 0:
        return np.zeros(len(t_s), bool)
    i = np.searchsorted(fix_t_s, t_s, side="right")  # fixes at or before t: fix_t_s[:i]
    last = fix_t_s[np.clip(i - 1, 0, len(fix_t_s) - 1)]
    return (i > 0) & (t_s - last <= window_s)


def divergence_limit_m(gnss_p95_m: float) -> float:
    """The no-divergence bound [m]: max(10 m, 3 x GNSS-only horizontal p95); 10 m when the p95 is unknown."""
    return max(DIVERGENCE_FLOOR_M, DIVERGENCE_P95_FACTOR * gnss_p95_m) if math.isfinite(gnss_p95_m) else DIVERGENCE_FLOOR_M


def max_error_where(err_m: np.ndarray, mask: np.ndarray) -> float:
    """Largest finite error [m] where ``mask``; nan if there is none."""
    e = err_m[mask & np.isfinite(err_m)]
    return float(e.max()) if len(e) else math.nan


def time_of_max_s(t_s: np.ndarray, err_m: np.ndarray, mask: np.ndarray) -> float:
    """Time [s] of the largest finite error where ``mask`` (the first if tied); nan if there is none."""
    ok = mask & np.isfinite(err_m)
    return float(t_s[ok][np.argmax(err_m[ok])]) if ok.any() else math.nan


def entry_error_m(t_s: np.ndarray, err_m: np.ndarray, t_start_s: float) -> float:
    """Horizontal error [m] at a segment's start: the first finite one at or after ``t_start_s`` (nan: none)."""
    after = (t_s >= t_start_s) & np.isfinite(err_m)
    return float(err_m[after][0]) if after.any() else math.nan


def drift_growth_pct(max_error_m: float, entry_error_m: float, length_m: float) -> float:
    """Error growth through a segment in % of its length: 100 x max(0, max - entry) / length.

    nan without a length; inf when the track has no position in the segment (nothing bounds it).
    """
    if not length_m > 0:
        return math.nan
    if math.isnan(max_error_m) or math.isnan(entry_error_m):
        return math.inf
    return 100.0 * max(0.0, max_error_m - entry_error_m) / length_m


def gnss_return_times_s(fix_t_s: np.ndarray, min_gap_s: float = RETURN_GAP_MIN_S,
                        gap_intervals: float = RETURN_GAP_INTERVALS) -> np.ndarray:
    """Times [s] of the first usable fix after each pause >= max(min_gap_s, gap_intervals x median interval)."""
    t = np.sort(np.asarray(fix_t_s, float))
    if len(t) < 3:
        return np.array([])
    d = np.diff(t)
    gap = max(min_gap_s, gap_intervals * float(np.median(d)))
    return t[1:][d >= gap]


def recovery_ratio(t_s: np.ndarray, fused_err_m: np.ndarray, gnss_err_m: np.ndarray, t_return_s: float,
                   delay_s: float = RECOVERY_DELAY_S, window_s: float = RECOVERY_WINDOW_S,
                   floor_m: float = RECOVERY_FLOOR_M) -> float:
    """Worst fused error over [t_return + delay, + window] / max(floor, worst GNSS-only error there).

    The same statistic on both sides: against the GNSS-only median, a track that simply was the fixes failed
    (metre-level fixes' worst over 10 s is often 2-3 x their median), so the criterion judged the receiver's
    own spread rather than the way back.
    nan when the window holds no GNSS-only error (GNSS gone again, drive over);
    inf when the fused track has no position there.
    """
    w = (t_s >= t_return_s + delay_s) & (t_s <= t_return_s + delay_s + window_s)
    g = gnss_err_m[w & np.isfinite(gnss_err_m)]
    if len(g) == 0:
        return math.nan
    f = fused_err_m[w]
    if not np.isfinite(f).all():
        return math.inf
    return float(f.max()) / max(floor_m, float(g.max()))

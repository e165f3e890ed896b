"""Plausibility of the wheel speed: does it agree with the GNSS speed, or differ by a constant factor?

A constant factor between the two is a configuration error, not noise: km/h
fed as m/s (3.6), m/s as km/h (1/3.6), mph (1.609), the wrong tick count or
circumference (e.g. 2). The check compares, over every chord between
consecutive GNSS fixes of a moving vehicle, the distance the track's speed
column integrates to with the chord's length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_GNSS_SPEED_MPS = 3.0  # slower chords are dominated by position noise
MAX_CHORD_GAP_S = 1.5  # fixes further apart (a gap) give no chord
CHORD_S = 1.0  # a chord spans at least this long: over one 10 Hz epoch the position noise would bias its length up
MIN_CHORDS = 20
TOLERANCE = 0.15  # |factor - 1| above this is implausible ...
MIN_STEADY = 0.5  # ... when at least this share of the chords is within STEADY_BAND of the factor: a wrong unit or count, not noise
STEADY_BAND = 0.15  # (the estimator's own bridging of "impossible" speeds distorts a share of the chords; the median sees through it)

# (factor, what it suggests), matched within KNOWN_FACTOR_TOLERANCE (relative)
KNOWN_FACTORS: tuple[tuple[float, str], ...] = (
    (3.6, "units? km/h given as m/s?"),
    (1.0 / 3.6, "units? m/s given as km/h?"),
    (1.609344, "units? mph given as km/h?"),
    (1.0 / 1.609344, "units? km/h given as mph?"),
    (2.0, "tick count? ticks_per_rev or wheel_circumference_m off by 2?"),
    (0.5, "tick count? ticks_per_rev or wheel_circumference_m off by 2?"),
)
KNOWN_FACTOR_TOLERANCE = 0.06


@dataclass(frozen=True)
class SpeedCheck:
    """Wheel (track) speed against GNSS chord speed.

    factor: median of (track distance / GNSS chord length) over the moving
    chords (nan: too few); steady: the share of chords within STEADY_BAND
    (relative) of it;
    message: the finding when implausible, else None.
    """

    name: str
    factor: float
    steady: float
    n_chords: int
    message: str | None

    @property
    def plausible(self) -> bool:
        return self.message is None


def speed_factor(
    gnss_t_s: np.ndarray,
    gnss_east_m: np.ndarray,
    gnss_north_m: np.ndarray,
    speed_t_s: np.ndarray,
    speed_mps: np.ndarray,
    max_chord_gap_s: float = MAX_CHORD_GAP_S,
    min_gnss_speed_mps: float = MIN_GNSS_SPEED_MPS,
) -> SpeedCheck:
    """The factor between a speed series and GNSS positions; all arrays 1-D, positions in a plane [m].

    gnss_*: shape (m,), time-ordered fixes; speed_*: shape (n,), time-ordered
    speeds [m/s] (nan rows are ignored).
    """
    gt, ge, gn = (np.asarray(a, float) for a in (gnss_t_s, gnss_east_m, gnss_north_m))
    ok = np.isfinite(gt) & np.isfinite(ge) & np.isfinite(gn)
    gt, ge, gn = gt[ok], ge[ok], gn[ok]
    st, sv = np.asarray(speed_t_s, float), np.asarray(speed_mps, float)
    ok = np.isfinite(st) & np.isfinite(sv)
    st, sv = st[ok], np.abs(sv[ok])
    if len(gt) < 2 or len(st) < 2:
        return _verdict(math.nan, math.nan, 0)
    # distance the speed integrates to, as a function of time (trapezoid)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (sv[1:] + sv[:-1]) * np.diff(st))])
    # chord from each fix to the first fix at least CHORD_S later, unless a gap lies between
    j = np.searchsorted(gt, gt + CHORD_S, side="left")
    have = j < len(gt)
    i = np.flatnonzero(have)
    j = j[have]
    gap_before = np.concatenate([[0], np.cumsum(np.diff(gt) > max_chord_gap_s)])
    no_gap = gap_before[j] == gap_before[i]
    dt = gt[j] - gt[i]
    chord = np.hypot(ge[j] - ge[i], gn[j] - gn[i])
    t0, t1 = gt[i], gt[j]
    use = no_gap & (dt > 0) & (dt <= CHORD_S + max_chord_gap_s) & (chord / np.where(dt > 0, dt, 1.0) >= min_gnss_speed_mps)
    use &= (t0 >= st[0]) & (t1 <= st[-1])
    if use.sum() < MIN_CHORDS:
        return _verdict(math.nan, math.nan, int(use.sum()))
    wheel = np.interp(t1[use], st, dist) - np.interp(t0[use], st, dist)
    ratio = wheel / chord[use]
    med = float(np.median(ratio))
    steady = float(np.mean(np.abs(ratio / med - 1.0) <= STEADY_BAND)) if med > 0 else 0.0
    return _verdict(med, steady, int(use.sum()))


def _verdict(factor: float, steady: float, n: int) -> SpeedCheck:
    name = "wheel speed vs GNSS speed"
    if not math.isfinite(factor) or abs(factor - 1.0) <= TOLERANCE or steady < MIN_STEADY:
        return SpeedCheck(name, factor, steady, n, None)
    hint = next((h for f, h in KNOWN_FACTORS if abs(factor / f - 1.0) <= KNOWN_FACTOR_TOLERANCE), "wheel circumference, tick count or units?")
    return SpeedCheck(name, factor, steady, n, f"wheel speed is {factor:.2f} x the GNSS speed ({hint})")


def drive_speed_check(drive, track) -> SpeedCheck:
    """:func:`speed_factor` of a drive's GNSS fixes against a track's ``speed_mps`` column."""
    from rtkdr.core.types import Fix
    from rtkdr.io.projection import Plane, fix_latlon

    fixes = [g for g in drive.gnss if g.fix != Fix.NONE]
    if len(fixes) < 2:
        return _verdict(math.nan, math.nan, 0)
    lat, lon = fix_latlon(fixes)
    plane = Plane.for_drive("tm", lat, lon)
    e, n = plane.to_grid(lat, lon)
    return speed_factor(np.array([g.t_s for g in fixes]), e, n, track.t_s, track.speed_mps)

"""What a run's track rests on: the shares of fused / dr-only / init rows, and when dr-only is suspicious.

Dead reckoning while GNSS is present (the row's fault flags lack
``gnss-stale``) and the car moving (a parked car holds its position on
purpose) means the fixes were rejected: a few per cent is normal (a
validation disagreeing, a jump), a fifth of the drive points at a wrong
setting (wheel units, lever arm, latency) or a receiver the validation does
not believe.

Given the drive's fixes (``rtkdr run`` passes them), a dr row counts only when
its latest fix belongs to a self-consistent run (rtkdr.replay.sanity.
self_consistent) and says something about the track:

- it lies within max(AGREE_FLOOR_M, AGREE_STD_FACTOR x its std) of the fused
  track: a fix that agrees with the track was refused, the fusion does not
  believe a good receiver;
- or farther than REFLECTION_MAX_M: no reflection moves a fix that far, the
  track has left the GNSS (dead reckoning on a wrong setting, a validation that
  never lets the fixes back in).

In between is a fix that lies about its accuracy: a street canyon's
reflections claim RTK fixed with 3 cm while 8-16 m off (docs/simulator.md), and
refusing them is the fusion working. The simulated urban-canyon drives
dead-reckon on 31-39 % of their GNSS rows, 3-4 % of them with such a fix; an
open highway whose validation never trusts the fixes (validation.
consecutive_epochs = 1000) on 36 %, 26 % (the track 700 m off).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rtkdr.core.monitor import FLAG_SEPARATOR, Flag
from rtkdr.core.types import Fix, Mode
from rtkdr.io.track import Track

DR_WITH_GNSS_WARN = 0.20  # share of GNSS-present rows in dr mode above which the run warns
# A refused fix agrees with the fused track within 5 x its own 1-sigma std (beyond noise for an
# honest receiver, as in rtkdr.replay.sanity), and never less than 2 m (the track's own error and the lever arm: the
# two agree to the lane, 3.5 m wide). Measured on the simulated urban-canyon seeds 0-2: 1 m, 2 m and 3 m count 2.1-3.5 %,
# 2.7-4.1 %, 3.3-4.7 % of the GNSS rows, far below the 20 % warning.
AGREE_FLOOR_M = 2.0
AGREE_STD_FACTOR = 5.0
# No reflection (NLOS, multipath) moves a fix farther than this: single-point modules in a canyon err 5-50 m
# (docs/simulator.md); the simulated urban-canyon drives' refused fixes lie at most 18 m from the track.
REFLECTION_MAX_M = 50.0


@dataclass(frozen=True)
class ModeShares:
    """Shares of the track's rows (0..1): fused = gnss + blend; dr_with_gnss: dr rows among the rows with GNSS
    present and the car moving."""

    n_rows: int
    fused: float
    dr_only: float
    init: float
    dr_with_gnss: float
    warning: str | None
    parked: float = 0.0  # rows at standstill (position held on purpose), whatever their mode
    dr_with_credible_fix: float | None = None  # dr rows whose latest fix is credible, among those rows (None: no fixes given)

    def line(self) -> str:
        text = f"rows: {100 * self.fused:.1f} % fused (gnss/blend), {100 * self.dr_only:.1f} % dr-only, {100 * self.init:.1f} % init"
        return text + (f"; {100 * self.parked:.1f} % parked (position held)" if self.parked > 0.0 else "")


@dataclass(frozen=True)
class TrackFixes:
    """The drive's fixes with a position, time-ordered, in the run's plane: t_s, east_m, north_m, h_std_m (nan: not reported)."""

    t_s: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    h_std_m: np.ndarray


def track_fixes(drive, plane) -> TrackFixes:
    """The :class:`TrackFixes` of a loaded drive (fix type 0 left out) in ``plane`` (the run's)."""
    fixes = sorted((g for g in drive.gnss if g.fix != Fix.NONE), key=lambda g: g.t_s)
    if not fixes:
        return TrackFixes(*(np.empty(0) for _ in range(4)))
    e, n = plane.fixes_to_grid(fixes)
    return TrackFixes(np.array([g.t_s for g in fixes], float), np.asarray(e, float), np.asarray(n, float),
                      np.array([g.h_std_m for g in fixes], float))


def credible_fixes(track: Track, fixes: TrackFixes) -> np.ndarray:
    """Per fix (bool): in a self-consistent run, and within max(AGREE_FLOOR_M, AGREE_STD_FACTOR x std) of the
    track or farther than REFLECTION_MAX_M from it (the module docstring)."""
    from rtkdr.replay.sanity import self_consistent, track_at

    ok = np.isfinite(fixes.t_s) & np.isfinite(fixes.east_m) & np.isfinite(fixes.north_m)
    std = np.where(np.isfinite(fixes.h_std_m) & (fixes.h_std_m > 0), fixes.h_std_m, 0.0)
    out = np.zeros(len(fixes.t_s), dtype=bool)
    if ok.sum() < 2:
        return out
    _, consistent = self_consistent(fixes.t_s[ok], fixes.east_m[ok], fixes.north_m[ok], std[ok])
    pe, pn = track_at(fixes.t_s[ok], np.asarray(track.t_s, float), np.asarray(track.east_m, float), np.asarray(track.north_m, float))
    dist = np.hypot(pe - fixes.east_m[ok], pn - fixes.north_m[ok])
    says = (dist <= np.maximum(AGREE_FLOOR_M, AGREE_STD_FACTOR * std[ok])) | (dist > REFLECTION_MAX_M)  # nan: no
    out[ok] = consistent & says
    return out


def mode_shares(track: Track, warn_above: float = DR_WITH_GNSS_WARN, fixes: TrackFixes | None = None) -> ModeShares:
    """The shares of the track's rows, and the dr-while-GNSS warning. ``fixes``: the drive's (:func:`track_fixes`):
    only dr rows whose latest fix is credible (:func:`credible_fixes`) count towards the warning; None: every dr
    row with GNSS present does."""
    n = len(track)
    if n == 0:
        return ModeShares(0, 0.0, 0.0, 0.0, 0.0, "the track is empty")
    mode = np.asarray(track.mode, dtype=object)
    fused = np.isin(mode, (Mode.GNSS, Mode.BLEND))
    dr = mode == Mode.DR
    init = mode == Mode.INIT
    faults = np.asarray(track.faults, dtype=object).tolist()
    present_for = {f: Flag.GNSS_STALE not in str(f).split(FLAG_SEPARATOR) for f in set(faults)}  # a few distinct values
    gnss_present = np.fromiter(map(present_for.__getitem__, faults), dtype=bool, count=n)
    # parked, the position is held on purpose (dr with "standstill: position held"): not fixes being rejected
    parked = np.asarray(track.standstill, dtype=bool)
    present = gnss_present & ~init & ~parked
    dr_with = float(dr[present].mean()) if present.any() else 0.0
    credible_share = None
    counted = dr_with
    if fixes is not None:
        credible = credible_fixes(track, fixes)
        latest = np.searchsorted(fixes.t_s, np.asarray(track.t_s, float), side="right") - 1
        row_credible = (latest >= 0) & credible[np.clip(latest, 0, None)] if len(credible) else np.zeros(n, dtype=bool)
        suspicious = dr & row_credible
        counted = float(suspicious[present].mean()) if present.any() else 0.0
        credible_share = float(row_credible[dr & present].mean()) if (dr & present).any() else 0.0
    warning = None
    if counted > warn_above:
        if fixes is None:
            warning = (f"dead reckoning on {100 * dr_with:.1f} % of the rows where GNSS is present (more than {100 * warn_above:.0f} %): "
                       "the fixes are being rejected; see the estimator's rejection table, the wheel-speed check and docs/faults.md")
        else:
            warning = (f"dead reckoning on {100 * counted:.1f} % of the rows where GNSS is present (more than {100 * warn_above:.0f} %) "
                       f"with fixes that agree with each other and with the track (within max({AGREE_FLOOR_M:g} m, "
                       f"{AGREE_STD_FACTOR:g} x their std)) or lie farther from it than a reflection can ({REFLECTION_MAX_M:g} m): "
                       "the fixes are being rejected; see the estimator's rejection table, the wheel-speed check and docs/faults.md")
    return ModeShares(n, float(fused.mean()), float(dr.mean()), float(init.mean()), dr_with, warning, float(parked.mean()), credible_share)

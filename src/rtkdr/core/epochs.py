"""3.2-3.3: the GNSS epoch ring buffer, the GPS heading fit and the interval-DR validation.

Each fix becomes an :class:`Epoch` with its odometry pose and the interval-DR
increment from the previous epoch (3.2). The heading is fitted through the
newest epochs (3.3.1); interval DR is replayed from an older epoch's GPS pose
to the newest fix, and its error, against a threshold, over
``consecutive_epochs`` epochs, is the trust decision (3.3 steps 3-5).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Callable, Final

from rtkdr.core.angles import wrap_pi
from rtkdr.core.config import Params
from rtkdr.core.dr import Increment, OdoPose, relative_increment
from rtkdr.core.fmath import isfinite
from rtkdr.core.inputs import RateLimits
from rtkdr.core.validation import HeadingFit, fit_heading, interval_dr_error_m, trusted

NAN: Final = math.nan
STILL_DISTANCE_M: Final = 0.01  # driven less than this since an epoch: it validates without a heading


class Epoch:
    """One GNSS epoch in the interval-DR ring buffer (3.2, 3.3); plane frame, SI."""

    __slots__ = ("t_s", "east_m", "north_m", "up_m", "fix", "std_m", "odo", "reverse", "inc", "gps_yaw", "gps_speed",
                 "usable_heading", "dr_yaw", "dr_yaw_std", "standing", "reported_std", "gps_yaw_std", "fit_span_s",
                 "fit_span_m", "fit_points")

    def __init__(self, t_s, east_m, north_m, up_m, fix, std_m, odo: OdoPose, reverse: bool):
        self.t_s = t_s  # time of validity (stamp minus latency) [s]
        self.east_m = east_m  # reference point (antenna minus lever arm) [m]
        self.north_m = north_m
        self.up_m = up_m
        self.fix = fix
        self.std_m = std_m  # 1-sigma horizontal [m]: the receiver's, else the fix type's default
        self.odo = odo  # the odometry pose at t_s
        self.reverse = reverse
        self.inc = Increment(0.0, 0.0, 0.0)  # from the previous epoch to this one
        self.gps_yaw = NAN  # vehicle grid yaw from the fit centred here [rad]
        self.gps_speed = NAN  # fitted horizontal speed [m/s]
        self.gps_yaw_std = NAN  # 1-sigma of gps_yaw from the fixes' std and the fitted span [rad]
        self.fit_span_s = NAN  # time spanned by the fit that gave gps_yaw [s]
        self.fit_span_m = NAN  # ... and the distance [m]
        self.fit_points = 0  # ... and the number of fixes in it (the diagnostics' validation_fit_points)
        self.dr_yaw = NAN  # fused heading at this epoch (validation only) [rad]
        self.dr_yaw_std = NAN  # ... and its 1-sigma [rad]
        self.standing = False  # the car was standing still at this epoch
        self.reported_std = False  # std_m came from the receiver (not a per-fix default)
        self.usable_heading = False


class EpochBuffer:
    """The ring of recent epochs, their GPS headings, and the trust decision of 3.3.

    ``widened``: the thresholds and the fit window of the Kalman fusion (issue 11: metre-level fixes, low
    rates); False gives the paper's 5-fix fit and thresholds. ``calibration_std`` returns DR's own
    (offset [rad/s], scale [1]) std, which widens the thresholds (zero for the paper's fusion).
    """

    def __init__(self, params: Params, limits: RateLimits, widened: bool, calibration_std: Callable[[], tuple[float, float]]):
        self.params = p = params
        self._limits = limits
        self._widened = widened
        self._calibration_std = calibration_std
        self._hdg_fixes = frozenset(p.gnss.heading_fixes)
        self._max_heading_noise = math.radians(p.validation.max_heading_noise_deg)
        self._max_heading_std = math.radians(p.validation.max_heading_std_deg)
        self.epochs: deque[Epoch] = deque(maxlen=p.validation.ring_epochs)
        self._errors: deque[float] = deque(maxlen=p.validation.consecutive_epochs)
        self._thresholds: deque[float] = deque(maxlen=p.validation.consecutive_epochs)
        self.error_m = NAN  # the newest validation error
        self.threshold_m = NAN  # ... and its threshold
        self.trusted = False
        self.trusted_since = math.inf  # when the current run of trusted epochs began
        self.latched = False  # a validation failure happened: GNSS must return to DR before it is applied
        self.latched_at = -math.inf  # the latest validation failure while initialised [s]
        self._run_start_s = -math.inf  # the first epoch after the latest gap in the fixes (an outage) [s]
        self.clear_record()

    def clear_record(self) -> None:
        """Forget the newest validation's record (a fix that never reached validation: too old, not newer)."""
        # the newest validation, as the step diagnostics report it (StepOutput.validation_*; issue 27): nan = not reached
        # (error_m and threshold_m stay: the track's validation_error_m holds the last one validated)
        self.base_kind = self.base_age_s = self.base_east_m = self.base_north_m = self.base_yaw_rad = NAN
        self.fit_points = self.fit_span_s = self.distance_m = self.error_fused_m = self.base_fused_yaw_rad = NAN
        self.window_passed = self.window_len = NAN

    def bridged_gap(self) -> None:
        """The speed sensor was silent longer than vehicle.max_gap_s: the odometry across the gap is a guess,
        so no epoch before it may be a base or part of a heading fit for the epochs after it."""
        self.epochs.clear()

    def append(self, ep: Epoch) -> bool:
        """Add the newest epoch with its interval increment; False (not added) if not newer than the last."""
        epochs = self.epochs
        if not epochs or ep.t_s - epochs[-1].t_s > self._limits.max_epoch_gap_s:
            self._run_start_s = ep.t_s
        if epochs:
            prev = epochs[-1]
            if ep.t_s <= prev.t_s:
                return False
            o0, odo = prev.odo, ep.odo
            ep.inc = relative_increment(o0.east_m, o0.north_m, o0.yaw_rad, odo.east_m, odo.north_m, odo.yaw_rad)
        epochs.append(ep)
        return True

    # ------------------------------------------------------------------ 3.3.1
    def fit_heading(self) -> Epoch | None:
        """3.3.1: GPS heading at the middle of the newest epochs; returns that epoch if usable.

        The paper fits 5 fixes. Here (issue 11) the window reaches back from the newest fix until it holds
        ``fit_points`` fixes and its driven distance is long enough for the fixes' std
        (sqrt(2) std / span <= max_heading_noise_deg), within ``max_fit_s`` and ``max_fit_points``:
        at 10 Hz RTK that is the paper's 5 fixes, at 1 Hz with 3 m fixes it is up to 10 s of road.
        The heading's std (sqrt(2) std / span) is kept with it for validation and initialisation.
        """
        if not self._widened:
            return self._fit_heading_paper()
        vp = self.params.validation
        epochs = self.epochs
        n_all = len(epochs)
        if n_all < 3:
            return None
        newest = epochs[-1]
        if newest.fix not in self._hdg_fixes:
            return None
        max_gap = self._limits.max_epoch_gap_s
        std = newest.std_m
        k = 1  # fixes in the window
        for i in range(n_all - 2, -1, -1):
            old, nxt = epochs[i], epochs[i + 1]
            if nxt.t_s - old.t_s > max_gap or old.fix not in self._hdg_fixes or newest.t_s - old.t_s > vp.max_fit_s:
                break
            k += 1
            std = max(std, old.std_m)
            if k >= vp.max_fit_points or (k >= vp.fit_points and newest.odo.dist_m - old.odo.dist_m >= max(
                    vp.min_baseline_m, math.sqrt(2.0) * std / math.tan(self._max_heading_noise))):
                break
        if k < vp.fit_points:
            return None
        window = [epochs[i] for i in range(n_all - k, n_all)]
        fit = self._window_fit(window)
        if fit is None:
            return None
        yaw_std = math.atan(math.sqrt(2.0) * std / fit.span_m)
        if yaw_std > self._max_heading_std:
            return None
        mid = window[k // 2]
        mid.gps_yaw_std = yaw_std
        mid.fit_span_s = window[-1].t_s - window[0].t_s
        mid.fit_span_m = fit.span_m
        mid.fit_points = k
        return _mark_heading(mid, fit)

    def _fit_heading_paper(self) -> Epoch | None:
        """3.3.1 as the paper fusion has it: the last ``fit_points`` fixes, a reported std gating the heading noise."""
        vp = self.params.validation
        n = vp.fit_points
        epochs = self.epochs
        if len(epochs) < n:
            return None
        window = [epochs[i] for i in range(len(epochs) - n, len(epochs))]
        max_gap = self._limits.max_epoch_gap_s
        if any(b.t_s - a.t_s > max_gap for a, b in zip(window, window[1:])):
            return None
        if any(e.fix not in self._hdg_fixes for e in window):
            return None
        fit = self._window_fit(window)
        mid = window[n // 2]
        if fit is None or (mid.reported_std and math.sqrt(2.0) * mid.std_m / fit.span_m > self._max_heading_noise):
            return None
        mid.fit_points = n
        return _mark_heading(mid, fit)

    def _window_fit(self, window: list[Epoch]) -> HeadingFit | None:
        """3.3.1's quadratic fit through the window; None when the car is too slow or the span too short."""
        vp = self.params.validation
        fit = fit_heading([e.t_s for e in window], [e.east_m for e in window], [e.north_m for e in window])
        if not (fit.speed_mps >= vp.min_speed_mps and fit.span_m >= vp.min_baseline_m and isfinite(fit.course_rad)):
            return None
        return fit

    # ------------------------------------------------------------------ 3.3 steps 3-5
    def validate(self, ep: Epoch, t_now: float, initialised: bool) -> None:
        """3.3 steps 3-5: replay interval DR from an older epoch's GPS pose; error; trust."""
        base, increments, fallback = self._base_for(ep)
        self.clear_record()
        if base is None:
            err, thr = NAN, self.params.validation.max_error_m
            self.base_kind = 0.0
        else:
            err, thr = self._replay_error(ep, base, increments, fallback)
            self._record_base(ep, base, fallback)
        self.error_m, self.threshold_m = err, thr
        self._errors.append(err)
        self._thresholds.append(thr)
        self.window_len = float(len(self._errors))
        self.window_passed = float(sum(1 for e, t in zip(self._errors, self._thresholds) if e < t))
        was_trusted = self.trusted
        self.trusted = trusted(self._errors, self._thresholds, self.params.validation.consecutive_epochs)
        if self.trusted and not was_trusted:
            self.trusted_since = t_now
        if initialised and err > thr and not fallback:
            # GNSS jumped or ramped away from DR: even once it is self-consistent again it must come back to
            # where DR says the car is (a multipath plateau is consistent with itself, not with DR). Not from the
            # fused-heading fallback: there the heading may be what is wrong, and a latch would hold GNSS off
            # (tests/test_robustness_rows.py: an over-confident filter's way back came 30 s late)
            self.latched, self.latched_at = True, t_now

    def _record_base(self, ep: Epoch, base: Epoch, fallback: bool) -> None:
        """What the validation replayed from (StepOutput.validation_*; types.VALIDATION_BASE_KINDS)."""
        if fallback:
            self.base_kind = 4.0
        elif base.usable_heading:
            self.base_kind = 1.0
            self.fit_points, self.fit_span_s = float(base.fit_points), base.fit_span_s
        else:
            self.base_kind = 2.0 if base.standing and isfinite(base.dr_yaw) else 3.0
        self.base_age_s = ep.t_s - base.t_s
        self.base_east_m, self.base_north_m = base.east_m, base.north_m
        self.distance_m = ep.odo.dist_m - base.odo.dist_m

    def _base_for(self, ep: Epoch) -> tuple[Epoch | None, list[Increment], bool]:
        """The epoch to replay from (lookback_s old, with a heading), the increments from it to ``ep`` (oldest first),
        and whether it is the fused-heading fallback."""
        vp = self.params.validation
        base = None
        increments: list[Increment] = []
        # the newest GPS headings lag half a fit window (up to max_fit_s / 2 at low rates or with metre-level fixes)
        max_age = max(3.0 * vp.lookback_s, vp.max_fit_s) if self._widened else 3.0 * vp.lookback_s
        # beyond the paper (issue 11): the first fixes after an outage have no GPS heading to replay from (a fit
        # needs several), so the newest epoch old enough may be replayed from with the fused heading, its std in
        # the threshold; a fallback, never the worse of two (that locked GNSS out on a wrong heading). Only then:
        # at a parking standstill it kept GNSS trusted and h_std at the fixes' claimed 2 cm while they erred 4 cm
        may_fall_back = self._widened and ep.t_s - self._run_start_s <= max_age
        fallback, n_fallback = None, 0
        for old in reversed(self.epochs):
            if old is ep:
                increments.append(old.inc)
                continue
            age = ep.t_s - old.t_s
            if age > max_age:
                break
            # a base needs a heading to replay from: a GPS one, the held DR one of a standstill epoch, or none
            # at all when the car has not moved since
            if age >= vp.lookback_s and (
                old.usable_heading or (old.standing and isfinite(old.dr_yaw)) or ep.odo.dist_m - old.odo.dist_m < STILL_DISTANCE_M
            ):
                base = old
                break
            if may_fall_back and fallback is None and age >= vp.lookback_s and isfinite(old.dr_yaw_std):
                fallback, n_fallback = old, len(increments)
            increments.append(old.inc)
        is_fallback = base is None and fallback is not None
        if is_fallback:
            base = fallback
            del increments[n_fallback:]  # those reach past the fallback base
        increments.reverse()  # oldest first; base.inc (into the base) is not replayed
        return base, increments, is_fallback

    def _replay_error(self, ep: Epoch, base: Epoch, increments: list[Increment], fallback: bool) -> tuple[float, float]:
        """Interval DR from ``base`` replayed to ``ep``: (its error against the fix [m], the threshold [m]).
        fallback: the base has no GPS heading and replays with the fused one (see _base_for)."""
        vp = self.params.validation
        if base.usable_heading:
            yaws = [base.gps_yaw]
            if (not self._widened or vp.replay_fused_heading) and isfinite(base.dr_yaw):
                # paper fusion, optional: the fused heading too, keeping the worse (catches a ramp that tilts
                # the GPS heading with it, but a wrong fused heading then refuses good GNSS for good)
                yaws.append(base.dr_yaw)
        else:
            yaws = [base.dr_yaw if isfinite(base.dr_yaw) else 0.0]  # 0.0: no motion since, no rotation
        errs = [interval_dr_error_m(base.east_m, base.north_m, y, increments, ep.east_m, ep.north_m) for y in yaws]
        err = max(errs)
        self.base_yaw_rad = yaws[0]
        if len(errs) > 1:
            self.error_fused_m, self.base_fused_yaw_rad = errs[1], yaws[1]
        dist = ep.odo.dist_m - base.odo.dist_m
        thr = vp.max_error_m + vp.error_per_m * dist
        if self._widened:
            # beyond the paper (issue 11): what the fixes' own errors allow, so metre-level fixes can agree
            # (their std, and the base heading's std over the replayed distance); RTK fixed keeps the paper's gate
            yaw_std = base.gps_yaw_std if base.usable_heading else base.dr_yaw_std
            if not isfinite(yaw_std):
                yaw_std = 0.0
            off_std, scale_std = self._calibration_std()
            # the fixes' std, except from the fallback base: over its lookback_s a fix moves by its white noise,
            # not its std (mostly bias), and a portal's multipath ramp must fail here
            thr += (0.0 if fallback else vp.std_factor * math.hypot(ep.std_m, base.std_m)) + dist * (
                math.tan(min(yaw_std, 1.0)) + scale_std + 0.5 * off_std * (ep.t_s - base.t_s))
        return err, thr


def _mark_heading(mid: Epoch, fit: HeadingFit) -> Epoch:
    """Store the fit's heading at its middle epoch. The course is the direction of travel; the vehicle's
    nose points the other way in reverse."""
    mid.gps_yaw = wrap_pi(fit.course_rad + (math.pi if mid.reverse else 0.0))
    mid.gps_speed = fit.speed_mps
    mid.usable_heading = True
    return mid

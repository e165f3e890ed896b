"""3.5 with an error-state Kalman filter (``fusion.method = ekf``, the default; docs/algorithm.md "Fusion").

The nominal state is the shared fused pose plus the calibrations (yaw-rate
offset, wheel scale, GNSS latency: :class:`rtkdr.core.calibrator.Calibrator`) and the GNSS bias
(:class:`rtkdr.core.gnss_error.GnssErrorModel`); :mod:`rtkdr.core.ekf` keeps the 8 x 8 covariance of their errors. A fix that
3.3 trusts is weighted against DR's covariance, gated, and its correction is
injected: the position part as a correction the output converges to linearly
(no jumps, as 3.5.2), the rest into the heading and the calibrations. The GPS
heading of non-overlapping fits is a second measurement (3.5.1); the clock
regression of the input monitor a third (the latency).
"""

from __future__ import annotations

import math
from typing import Final

from rtkdr.core import ekf
from rtkdr.core.angles import wrap_pi
from rtkdr.core.epochs import Epoch
from rtkdr.core.fmath import isfinite
from rtkdr.core.fusion import correction_speed_mps
from rtkdr.core.fusion_api import FusedPose
from rtkdr.core.gnss_error import EKF_FIX_CLASS, GnssErrorModel, fix_class
from rtkdr.core.monitor import ClockOffsetMonitor
from rtkdr.core.smoother import SmootherRecord
from rtkdr.core.types import Reason

DISAGREEMENT_SHARE: Final = 0.5  # h_std >= this x the recent disagreement of self-consistent fixes with the output
DISAGREEMENT_TAU_S: Final = 10.0  # ... which decays with this time constant once they agree again
CLOCK_PAIR_STD_S: Final = 0.05  # 1-sigma of one clock-offset regression estimate, before its pairs' overlap is counted
REANCHORED: Final = "way back: GNSS self-consistent but far from DR, re-anchored"
CONFIDENCE_RESET: Final = "way back: fixes refused too long, filter confidence reset"


CALIBRATION_STATES: Final = (ekf.OFFSET, ekf.SCALE, ekf.LATENCY)


class EkfFusion(FusedPose):
    """The error-state Kalman fusion on the shared fused pose (``P``: the covariance, None before initialisation)."""

    def __init__(self, *args, clockmon: ClockOffsetMonitor, **kwargs):
        super().__init__(*args, **kwargs)
        p, deg = self.params, math.radians
        kp = p.ekf
        self.clockmon = clockmon
        self.P: list[list[float]] = []  # the error covariance (core/ekf.py); empty until initialised
        self._q_pos = kp.pos_noise_m2_per_m
        self._q_yaw = deg(kp.yaw_noise_dps) ** 2
        # drift.enabled / scale.enabled / latency.enabled = false freeze the state (no variance: never learned)
        self._q_offset = deg(kp.offset_walk_dps) ** 2 if p.drift.enabled else 0.0
        self._q_scale = kp.scale_walk_frac ** 2 if p.scale.enabled else 0.0
        self._q_latency = kp.latency_walk_s ** 2 if p.latency.enabled else 0.0
        self.gnss = GnssErrorModel(p)  # the GNSS bias states' model and the fix weights
        self._gated_since = math.inf  # first of an unbroken run of gated, validation-trusted fixes
        self._refused_since = math.inf  # first of an unbroken run of usable fixes not applied (any reason)
        self._usable_t = -math.inf  # the last usable fix the filter saw
        self._latency_t = -math.inf  # last latency measurement from the clock regression
        self._disagree_m, self._disagree_t = 0.0, 0.0  # recent GNSS-vs-output disagreement (a decaying peak) [m], [s]
        self._hdg_prev: Epoch | None = None  # the last GPS heading the filter compared (non-overlapping fits)
        self._heading_t = -math.inf  # last GPS heading applied
        self._still_offset_var = deg(kp.standstill_offset_std_dps) ** 2
        self.n_updates = 0  # measurements injected (and re-anchors, resets): the smoother's record tells steps apart
        self.recorder: SmootherRecord | None = None  # set for an offline run (rtkdr.core.smoother)
        self.gate_d2 = math.nan  # the last fix's squared Mahalanobis distance (the engine resets it per fix; issue 27)

    # ------------------------------------------------------------------ start and predict
    def initialise(self, ep: Epoch, heading_epoch: Epoch, t_s: float, still_total_s: float) -> None:
        """The fix's std, the GPS heading's std plus what an unknown offset turned the odometry since that epoch,
        and the calibrations' priors (cold or from a file)."""
        self.start(ep, heading_epoch, t_s)
        p, deg = self.params, math.radians
        kp = p.ekf
        learned = self.cal.learned
        offset_std = deg(kp.calibrated_offset_std_dps if learned else kp.initial_offset_std_dps)
        if still_total_s >= p.drift.standstill_tau_s:
            offset_std = min(offset_std, deg(kp.standstill_offset_std_dps))  # watched at rest before moving off
        if not p.drift.enabled:
            offset_std = self._heading_drift_rps  # not learned: the configured residual, kept as a considered error
        scale_std = (kp.calibrated_scale_std_frac if learned else kp.initial_scale_std_frac) if p.scale.enabled else 0.0
        latency_std = (kp.calibrated_latency_std_s if learned else kp.initial_latency_std_s) if p.latency.enabled else 0.0
        since_s = max(t_s - heading_epoch.t_s, 0.0)
        yaw_std = math.hypot(heading_epoch.gps_yaw_std if isfinite(heading_epoch.gps_yaw_std) else self.heading_std_rad,
                             offset_std * since_s)
        self.heading_std_rad = yaw_std
        white_m2, bias_m2 = self.gnss.start(ep)
        self.P = ekf.diagonal((white_m2 + bias_m2, white_m2 + bias_m2, yaw_std ** 2, offset_std ** 2, scale_std ** 2,
                               latency_std ** 2, bias_m2, bias_m2))
        # the position starts at the fix: its error is the fix's, of which the bias part is the bias state's
        # (known limit, docs/algorithm.md: the model says anti-correlated; the sign that is right collapses less at
        # the first update but, with a fix type's 2.5 m default std, keeps the bundled drive's position loose longer)
        P = self.P
        for i, b in ((ekf.E, ekf.BIAS_E), (ekf.N, ekf.BIAS_N)):
            P[i][b] = P[b][i] = bias_m2

    def predict(self, dt_s: float, dist_2d_m: float, dyaw_rad: float, yaw_fresh: bool, standstill: bool, still_s: float) -> None:
        """The pose advances (3.2); its covariance over the step (core/ekf.py).

        At rest the heading is held (no heading noise, the offset does not act) and, once the rate has been
        watched for drift.standstill_tau_s, the offset's variance is capped: it is observed directly.
        """
        d_east, d_north = self.advance(dt_s, dist_2d_m, dyaw_rad)
        P = self.P
        turning = yaw_fresh and not standstill
        if (self._drift_on and standstill and still_s >= self.params.drift.standstill_tau_s
                and P[ekf.OFFSET][ekf.OFFSET] > self._still_offset_var):
            ekf.set_variance(P, ekf.OFFSET, self._still_offset_var)
        rec = self.recorder
        before = [row[:] for row in P] if rec is not None else None
        decay, q_bias = self.gnss.advance(dt_s)
        ekf.predict(P, d_east, d_north, dt_s if turning else 0.0, self._q_pos * abs(dist_2d_m),
                    self._q_yaw * dt_s if turning else 0.0, self._q_offset * dt_s, self._q_scale * dt_s, self._q_latency * dt_s,
                    decay, q_bias)
        if not yaw_fresh:  # turning unobserved: the heading may be off by up to this rate
            ekf.grow_std(P, ekf.YAW, self._stale_yaw_rps * dt_s)
        if rec is not None and before is not None:
            rec.predicted(d_east, d_north, dt_s if turning else 0.0, decay, before, [row[:] for row in P],
                                    self.nominal(), self.n_updates)

    def bridged_gap(self, dt_s: float) -> None:
        """After a gap of the speed sensor (issue 28: CAN silent 5 s, then the first fixes moved the yaw-rate offset
        by 0.34 deg/s and --save-calib kept it): the turning over the gap was not observed, so the heading grows
        as for a stale yaw rate (error.stale_yaw_heading_dps) and the position as for a bridged speed
        (monitor.bridge_accel_mps2); the calibration states (offset, scale, latency) lose their correlations with
        the rest (block-diagonal: still positive semi-definite), so what the fixes after it show moves the pose,
        not the calibration."""
        P = self.P
        ekf.grow_std(P, ekf.YAW, self._stale_yaw_rps * dt_s)
        grow = 0.5 * self.params.monitor.bridge_accel_mps2 * dt_s * dt_s
        ekf.grow_std(P, ekf.E, grow)
        ekf.grow_std(P, ekf.N, grow)
        for i in CALIBRATION_STATES:
            for j in range(ekf.N_STATES):
                if j != ekf.OFFSET and j != ekf.SCALE and j != ekf.LATENCY:
                    P[i][j] = 0.0
                    P[j][i] = 0.0

    def nominal(self) -> tuple[float, ...]:
        """The estimate in the error state's order: position with the correction still to blend in, yaw, offset,
        scale, latency, GNSS bias (SI)."""
        cal = self.cal
        return (self.east_m + self.corr_east_m, self.north_m + self.corr_north_m, self.yaw_rad, cal.drift.value,
                cal.scale.value, cal.latency.value, self.gnss.east_m, self.gnss.north_m)

    def end_step(self, t_s: float) -> None:
        """An output step is complete: the smoother's record takes it."""
        if self.recorder is not None:
            floor = DISAGREEMENT_SHARE * self._disagree_m * math.exp(-(t_s - self._disagree_t) / DISAGREEMENT_TAU_S)
            self.recorder.step(t_s, self.P, self.nominal(), self.n_updates, floor)

    def grow(self, d_heading_rad: float, d_pos_m: float) -> None:
        P = self.P
        if d_heading_rad:
            ekf.grow_std(P, ekf.YAW, d_heading_rad)
        if d_pos_m:
            ekf.grow_std(P, ekf.E, d_pos_m)
            ekf.grow_std(P, ekf.N, d_pos_m)

    # ------------------------------------------------------------------ outputs
    def calibration_std(self) -> tuple[float, float]:
        """DR's own uncertainty for validation (issue 11): the yaw-rate offset's std [rad/s] and the wheel scale's [1].

        An offset not yet learned bends the replayed interval DR by ~ distance x offset x time / 2: the threshold
        allows it, so a cold start with a large offset can still be validated (and the offset then learned).
        """
        P = self.P
        if not P:
            kp = self.params.ekf
            learned = self.cal.learned
            return (math.radians(kp.calibrated_offset_std_dps if learned else kp.initial_offset_std_dps),
                    kp.calibrated_scale_std_frac if learned else kp.initial_scale_std_frac)
        return math.sqrt(P[ekf.OFFSET][ekf.OFFSET]), math.sqrt(P[ekf.SCALE][ekf.SCALE])

    def errors(self, t_s: float) -> tuple[float, float]:
        """(h_std_m without the pending correction, heading std [rad]): from P, and at least DISAGREEMENT_SHARE x
        the recent disagreement of self-consistent fixes with the output (decaying)."""
        P = self.P
        h_std = math.sqrt(P[0][0] + P[1][1])
        if self._disagree_m > 0.0:
            own = DISAGREEMENT_SHARE * self._disagree_m * math.exp(-(t_s - self._disagree_t) / DISAGREEMENT_TAU_S)
            if own > h_std:
                h_std = own
        self.h_std_m, self.heading_std_rad = h_std, math.sqrt(P[2][2])
        return self.h_std_m, self.heading_std_rad

    def settled(self) -> bool:
        """Offset and scale known to their calibrated-file std."""
        P, kp = self.P, self.params.ekf
        return (math.sqrt(P[ekf.OFFSET][ekf.OFFSET]) <= math.radians(kp.calibrated_offset_std_dps)
                and math.sqrt(P[ekf.SCALE][ekf.SCALE]) <= kp.calibrated_scale_std_frac)

    # ------------------------------------------------------------------ measurements
    def update(self, ep: Epoch, heading_epoch: Epoch | None, t_s: float, standstill: bool, imu_seen: bool) -> None:
        """A validated epoch: the mount angle (vertical) stays 3.4.2's; the filter learns offset, scale and latency
        from the fix and the GPS heading themselves."""
        if self.epochs.trusted:
            self.cal.learn_mount(ep, imu_seen)
        else:
            self.cal.forget_bases(mount_only=True)
        self._position_update(ep, t_s, standstill)
        if heading_epoch is not None:
            self.last_heading_epoch = heading_epoch
            self._heading_update(heading_epoch, t_s, standstill)

    def _position_update(self, ep: Epoch, t_s: float, standstill: bool) -> None:
        """3.5.2 with the filter: the fix weighted against DR's covariance, gated, and a way back.

        The fix's variance is its std (the receiver's, else the fix type's default), inflated by the spread
        observed for its fix class; ekf.corr_share of it is the GNSS bias state's (canyon errors stay on one
        side for tens of seconds), the rest is the measurement's white noise.

        Ways back (issue 11: no state in which good GNSS is refused for ever): a fix that 3.3 trusts but the
        gate refuses for ``reanchor_s`` in a row means DR is wrong (GNSS agrees with DR's shape, not with its
        position): the position covariance opens by the innovation and the heading restarts from the GPS
        heading. Fixes refused for ``reset_s`` for any reason reset the filter's confidence in its
        calibration (offset and heading back to their priors), so the thresholds of 3.3 widen too.
        """
        de, dn = self.odo.since(ep.odo, self.yaw_rad)
        # the fix against the output (what honesty judges) and against the output plus the estimated bias (the filter)
        raw_e = ep.east_m - (self.east_m + self.corr_east_m - de)
        raw_n = ep.north_m - (self.north_m + self.corr_north_m - dn)
        if not self.position_usable(ep, standstill):
            if standstill and ep.fix in self._pos_fixes and self.epochs.trusted:
                # at rest the position is held, but what self-consistent fixes say about it still counts for h_std
                self._observe_disagreement(t_s, math.hypot(raw_e, raw_n))
            return
        P = self.P
        gnss = self.gnss
        cls = fix_class(ep.fix)
        gnss.claim(ep, cls)
        # a fix of another class is judged with its own bias model, which stays only if the fix is applied: a
        # refused jump claiming RTK fixed must not wipe the bias learned from the single-point fixes around it
        kept = gnss.kept(P) if cls != gnss.cls else None
        r = gnss.bias_for(P, ep, cls)
        innov_e, innov_n = raw_e - gnss.east_m, raw_n - gnss.north_m
        # the latency is left to the clock regression (latency_measurement): in positions it trades with an offset
        he, hn = ekf.position_h(dn, -de)
        d2 = ekf.mahalanobis2(P, he, hn, r, innov_e, innov_n)
        self.gate_d2 = d2
        if self._refused_since == math.inf or t_s - self._usable_t > self.limits.max_epoch_gap_s:
            # a run of refused fixes; a gap in the fixes (a tunnel) starts a new one: time without fixes is not
            # time with refused ones (else the first refused fix after a long tunnel reset a good calibration)
            self._refused_since = t_s
        self._usable_t = t_s
        if self.epochs.trusted:
            self._observe_disagreement(t_s, math.hypot(raw_e, raw_n))
            gnss.observe_spread(ep, cls, d2, t_s)
        n_before = self.n_updates
        if self._refused(ep, t_s, innov_e, innov_n, d2):
            if kept is not None and self.n_updates == n_before:
                gnss.restore(P, kept)
            return
        self._gated_since = self._refused_since = math.inf
        self.epochs.latched = False
        dx = [0.0] * ekf.N_STATES
        ekf.scalar_update(P, he, r, innov_e, dx)
        ekf.scalar_update(P, hn, r, innov_n, dx)
        self._inject(dx)
        fp, kp = self.params.fusion, self.params.ekf
        corr_m = math.hypot(self.corr_east_m, self.corr_north_m)
        self.corr_speed_mps = correction_speed_mps(corr_m, fp.blend_time_s, fp.min_correction_mps, kp.max_correction_mps)
        self.t_applied_s = t_s
        self.reason = Reason.NONE

    def _observe_disagreement(self, t_s: float, innov_m: float) -> None:
        """Honesty (issue 11): a self-consistent fix that disagrees with the output by d means one of the two is off
        by about d; until they agree again the reported h_std is at least DISAGREEMENT_SHARE x d (a peak that
        decays over DISAGREEMENT_TAU_S), whichever the filter believes."""
        decayed = self._disagree_m * math.exp(-(t_s - self._disagree_t) / DISAGREEMENT_TAU_S)
        self._disagree_m, self._disagree_t = max(innov_m, decayed), t_s

    def _refused(self, ep: Epoch, t_s: float, innov_e: float, innov_n: float, d2: float) -> bool:
        """Not trusted, latched, or gated (counted with its reason); a long gated run re-anchors instead (False)."""
        kp, fp, epochs = self.params.ekf, self.params.fusion, self.epochs
        latch = False
        if epochs.latched and epochs.trusted:
            # after a validation failure (a jump or ramp away from DR) the receiver's std is not believed: a large
            # correction waits until GNSS has stayed self-consistent longer than a multipath plateau lasts (3.5.2's
            # latch, kept for the filter: a plateau agrees with itself, not with DR)
            # DR's own uncertainty may explain a larger correction (after a long tunnel DR may be far off), but only
            # once a GPS heading has been applied since the latch began and then within ekf.latch_chi2: a heading
            # that agrees with DR's says DR has not drifted sideways (through the yaw-position correlation the
            # cross-track variance shrinks), so a multipath plateau at a tunnel exit stays latched; one that
            # disagrees moves DR toward the fixes, which then pass
            # (RTK fixes only: a metre-level fix's std already spans its multipath, and DR's covariance widens its
            # threshold as before)
            # A correction beyond ekf.latch_max_multipath_m is no plateau (a wrong integer fix is metres off, not
            # tens): there DR's covariance decides alone, as for metre-level fixes.
            innov = math.hypot(innov_e, innov_n)
            dr_small = fp.latch_sigma * math.hypot(ekf.position_std_m(self.P), ep.std_m) + fp.latch_small_m
            if ep.fix in EKF_FIX_CLASS:
                small = fp.latch_sigma * ep.std_m + fp.latch_small_m
                explained = (self._heading_t >= epochs.latched_at and d2 <= kp.latch_chi2) or (
                    kp.latch_max_multipath_m < innov <= dr_small)
            else:
                small, explained = dr_small, False
            latch = innov > small and not explained and t_s - epochs.trusted_since < fp.latch_confirm_s
        if not (not epochs.trusted or latch or d2 > kp.gate_chi2):
            return False
        if t_s - self._refused_since >= kp.reset_s:
            self._reset_confidence(t_s)
        if not epochs.trusted:
            self._gated_since = math.inf
            self.reject(Reason.NOT_TRUSTED)
            return True
        if latch:
            self.reject(Reason.LATCH)
            return True
        if self._gated_since == math.inf:
            self._gated_since = t_s
        if t_s - self._gated_since < kp.reanchor_s:
            self.reject(Reason.GATE)
            return True
        self._reanchor(t_s, innov_e, innov_n)
        return False

    def _heading_update(self, h: Epoch, t_s: float, standstill: bool) -> None:
        """3.5.1 with the filter: a stable GPS heading as a measurement of the heading at its epoch.

        Only fits that share no fix with the previous one are compared (overlapping fits agree with each
        other whatever the truth); the heading is consistent when it matches the previous one carried forward
        by DR within fusion.heading_consistency_deg for ekf.heading_consistent_fits in a row. Its variance is
        the observed spread of those residuals (it sees the receiver's correlated error the way the fit does,
        unlike the std-based sqrt(2) std / span), floored at error.min_heading_std_deg. The heading at the epoch
        is the heading now minus the odometry's turn since, which the offset enters over the elapsed time.
        """
        prev = self._hdg_prev
        if prev is not None and h.t_s - prev.t_s < h.fit_span_s:
            return  # shares fixes with the previous one
        self._hdg_prev = h
        if prev is None or h.t_s - prev.t_s > 2.0 * max(h.fit_span_s, self.limits.max_epoch_gap_s):
            self._consistent = 0
            return
        if not self.heading_residual(h, prev):
            return
        if not (self.epochs.trusted and self._consistent >= self.params.ekf.heading_consistent_fits and h.fix in self._hdg_fixes
                and not standstill):
            return
        # two fits' errors in each residual: one heading's variance is half their mean square
        resid = self._heading_resid
        spread2 = 0.5 * sum(r * r for r in resid) / len(resid)
        r = max(spread2, self._min_heading_std ** 2) + self.gnss.heading_var(h)
        P = self.P
        hy = [0.0] * ekf.N_STATES
        hy[ekf.YAW] = 1.0
        hy[ekf.OFFSET] = t_s - h.t_s  # yaw at the epoch = yaw now - sum(raw - offset) dt since
        innov = wrap_pi(h.gps_yaw - self.odo.yaw_at_epoch(self.yaw_rad, h.odo))
        if innov * innov > self.params.ekf.gate_chi2 * 0.5 * (ekf.variance_along(P, hy) + r):  # 1 dof: half the 2-dof gate
            return
        dx = [0.0] * ekf.N_STATES
        ekf.scalar_update(P, hy, r, innov, dx)
        self._inject(dx)
        self._heading_t = t_s

    def latency_measurement(self, t_s: float) -> None:
        """The clock-offset regression (speeds while accelerating) as a measurement of the filter's latency state.

        Issue 11: positions alone cannot tell a late clock from a position offset at a steady speed; the speed
        comparison can. The regression remembers ~clock_tau_s of pairs, so each of its (overlapping) estimates
        is given the variance of one pair in that many; its pairs are re-expressed after each change
        (``ClockOffsetMonitor.shift``), so it always reports the residual.
        """
        P, resid = self.P, self.clockmon.offset_s
        cfg = self.params.monitor
        if not P or not self.params.latency.enabled or not isfinite(resid) or t_s - self._latency_t < cfg.clock_window_s:
            return
        self._latency_t = t_s  # once per window: the regression's estimates overlap by clock_tau_s / clock_window_s
        band = self.params.latency.deadband_s
        if abs(self.cal.latency.value + resid) <= band:
            # a total latency this small is the regression's own bias (a few ms on simulated drives, more with an
            # unlearned mount angle): held at zero, so a late clock is learned and its noise is not
            resid = -self.cal.latency.value
            if resid == 0.0:
                return
        r = (CLOCK_PAIR_STD_S ** 2) * cfg.clock_tau_s / cfg.clock_window_s
        h = [0.0] * ekf.N_STATES
        h[ekf.LATENCY] = 1.0
        dx = [0.0] * ekf.N_STATES
        ekf.scalar_update(P, h, r, resid, dx)
        self._inject(dx)

    # ------------------------------------------------------------------ injection and the ways back
    def _inject(self, dx: list[float]) -> None:
        """Error state into the nominal state: the pose (position as a correction to converge to), the
        calibrations (offset, scale, latency), each kept within its configured limit.

        With drift.enabled = false the offset is a considered, not an estimated, state: its residual
        (error.heading_drift_dps) keeps growing the heading error, but it is never corrected or reduced."""
        self.n_updates += 1
        if not self._drift_on:
            dx[ekf.OFFSET] = 0.0
            ekf.set_variance(self.P, ekf.OFFSET, self._heading_drift_rps ** 2)
        self.corr_east_m += dx[ekf.E]
        self.corr_north_m += dx[ekf.N]
        self.gnss.inject(dx[ekf.BIAS_E], dx[ekf.BIAS_N])
        self.yaw_rad += dx[ekf.YAW]
        d_latency = self.cal.correct(dx[ekf.OFFSET], dx[ekf.SCALE], dx[ekf.LATENCY])
        if d_latency != 0.0:  # the clock regression reports the residual of what is in use
            self.clockmon.shift(d_latency)

    def _reanchor(self, t_s: float, innov_e: float, innov_n: float) -> None:
        """GNSS self-consistent but far from DR for reanchor_s: the position covariance opens by the innovation,
        and the heading restarts from the newest GPS heading (its std from the fit)."""
        P = self.P
        self.n_updates += 1
        ekf.inflate_position(P, innov_e * innov_e + innov_n * innov_n)
        self.gnss.restart(P)
        h = self.last_heading_epoch
        if h is not None and h.usable_heading and t_s - h.t_s <= self.params.ekf.reanchor_s:
            yaw_now = self.odo.yaw_now(h.gps_yaw, h.odo)
            self.yaw_rad += wrap_pi(yaw_now - self.yaw_rad)
            off_std = math.sqrt(P[ekf.OFFSET][ekf.OFFSET])
            ekf.set_variance(P, ekf.YAW, h.gps_yaw_std ** 2 + (off_std * (t_s - h.t_s)) ** 2)
        self.rejections[REANCHORED] += 1

    def _reset_confidence(self, t_s: float) -> None:
        """Fixes refused for ekf.reset_s: the filter trusts its calibration less (heading and offset back to their
        cold priors), so 3.3's thresholds widen and the position covariance grows with the distance driven until
        the gate lets GNSS in (longer than any multipath episode; the position itself is not opened)."""
        P = self.P
        kp = self.params.ekf
        self.n_updates += 1
        if self._drift_on:
            ekf.set_variance(P, ekf.OFFSET, max(P[ekf.OFFSET][ekf.OFFSET], math.radians(kp.initial_offset_std_dps) ** 2))
        ekf.set_variance(P, ekf.YAW, max(P[ekf.YAW][ekf.YAW], math.radians(self.params.error.initial_heading_std_deg) ** 2))
        self._refused_since = t_s
        self.rejections[CONFIDENCE_RESET] += 1

"""3.5 as the paper has it: heading blending, position blending, and the DR error estimate (``fusion.method = paper``).

A trusted, stable GPS heading is blended into the DR heading with a ratio that
grows with the time and distance since the last blend (3.5.1); a trusted fix
within the innovation gate becomes a correction the output converges to
linearly, and the error estimate is reset to the receiver's std (3.5.2-3.5.3);
between fixes the error grows with the distance and the heading error. The
calibrations learn from trusted epochs with the binary I-controllers (3.4).
"""

from __future__ import annotations

import math

from rtkdr.core.angles import wrap_pi
from rtkdr.core.epochs import Epoch
from rtkdr.core.fusion import blended_heading_std_rad, correction_speed_mps, grow_h_std_m, heading_blend_ratio
from rtkdr.core.fusion_api import FusedPose
from rtkdr.core.types import Reason


class PaperBlend(FusedPose):
    """The paper's fusion (3.5) on the shared fused pose."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._t_heading = -math.inf  # last heading blend
        self._dist_heading = 0.0  # odometry distance at the last heading blend [m]
        self._gated_since = math.inf  # first of an unbroken run of trusted fixes outside the gate

    def initialise(self, ep: Epoch, heading_epoch: Epoch, t_s: float, still_total_s: float) -> None:
        self.start(ep, heading_epoch, t_s)
        self._t_heading = t_s
        self._dist_heading = self.odo.dist_m

    def predict(self, dt_s: float, dist_2d_m: float, dyaw_rad: float, yaw_fresh: bool, standstill: bool, still_s: float) -> None:
        """3.2 and 3.5.3: the pose advances; the heading error grows with the residual offset, the position error
        with the distance and the heading error (Fig. 8)."""
        self.advance(dt_s, dist_2d_m, dyaw_rad)
        drift = self.cal.drift
        if not standstill:
            # the residual offset error: at least the configured drift, more while the controller still moves
            offset_err = math.hypot(self._heading_drift_rps, drift.step) if self._drift_on else self._heading_drift_rps
            self.heading_std_rad += offset_err * dt_s
        if not yaw_fresh:  # turning unobserved: the heading may be off by up to this rate
            self.heading_std_rad += self._stale_yaw_rps * dt_s
        p = self.params
        frac = p.error.calibrated_distance_error_frac if self.cal.scale.flips >= p.scale.settled_flips else p.error.distance_error_frac
        self.h_std_m = grow_h_std_m(self.h_std_m, dist_2d_m, self.heading_std_rad, frac)

    def grow(self, d_heading_rad: float, d_pos_m: float) -> None:
        self.heading_std_rad += d_heading_rad
        self.h_std_m += d_pos_m

    def calibration_std(self) -> tuple[float, float]:
        """The paper's thresholds do not widen with DR's own calibration error."""
        return 0.0, 0.0

    def errors(self, t_s: float) -> tuple[float, float]:
        """(h_std_m without the pending correction, heading std [rad])."""
        return self.h_std_m, self.heading_std_rad

    def settled(self) -> bool:
        return self.cal.settled()

    def update(self, ep: Epoch, heading_epoch: Epoch | None, t_s: float, standstill: bool, imu_seen: bool) -> None:
        """A validated epoch: learning (3.4) while trusted, then heading (3.5.1) and position (3.5.2) blending."""
        cal = self.cal
        if self.epochs.trusted:
            if heading_epoch is not None:
                cal.learn_drift(heading_epoch)
                cal.learn_latency(heading_epoch, self.odo)
            cal.learn_mount(ep, imu_seen)
            cal.learn_scale(ep)
        else:
            cal.forget_bases()
        if heading_epoch is not None:
            self._blend_heading(heading_epoch, t_s)
        self._blend_position(ep, t_s, standstill)

    def _blend_heading(self, h: Epoch, t_s: float) -> None:
        """3.5.1: blend a stable GPS heading into the DR heading."""
        fp = self.params.fusion
        prev = self.last_heading_epoch
        self.last_heading_epoch = h
        if prev is None or h.t_s - prev.t_s > self.limits.max_epoch_gap_s * 2:
            self._consistent = 0
            return
        self.heading_residual(h, prev)
        if not (self.epochs.trusted and self._consistent >= fp.heading_consistent_epochs and h.fix in self._hdg_fixes):
            return
        yaw_gps_now = self.odo.yaw_now(h.gps_yaw, h.odo)
        ratio = heading_blend_ratio(
            t_s - self._t_heading, self.odo.dist_m - self._dist_heading,
            fp.heading_time_const_s, fp.heading_dist_const_m, fp.heading_min_ratio, fp.heading_max_ratio,
        )
        self.yaw_rad += ratio * wrap_pi(yaw_gps_now - self.yaw_rad)
        resid = self._heading_resid
        gps_std = max(self._min_heading_std, math.sqrt(sum(r * r for r in resid) / len(resid)))
        self.heading_std_rad = max(self._min_heading_std, blended_heading_std_rad(self.heading_std_rad, gps_std, ratio))
        self._t_heading = t_s
        self._dist_heading = self.odo.dist_m

    def _blend_position(self, ep: Epoch, t_s: float, standstill: bool) -> None:
        """3.5.2: apply a trusted fix as a correction that the output converges to linearly."""
        fp = self.params.fusion
        if not self.position_usable(ep, standstill):
            return
        epochs = self.epochs
        if not epochs.trusted:
            # the gate's reset counts only an unbroken run of trusted fixes (a multipath plateau ends in a ramp)
            self._gated_since = math.inf
            self.reject(Reason.NOT_TRUSTED)
            return
        if ep.std_m > self.h_std_m:
            self.reject(Reason.STD)
            return
        de, dn = self.odo.since(ep.odo, self.yaw_rad)
        innov_e = ep.east_m - (self.east_m - de)
        innov_n = ep.north_m - (self.north_m - dn)
        innov = math.hypot(innov_e, innov_n)
        if epochs.latched:
            # the receiver's std is not believed after a detected jump: only DR's own error bound counts; and a
            # large correction waits until GNSS has stayed self-consistent for longer than a multipath plateau
            # lasts (after long DR the error bound is wide, and a plateau looks just like our own drift)
            gate = fp.latch_sigma * self.h_std_m + fp.gate_margin_m
            small = fp.latch_sigma * ep.std_m + fp.latch_small_m
            if innov > small and t_s - epochs.trusted_since < fp.latch_confirm_s:
                self.reject(Reason.LATCH)
                return
        else:
            gate = fp.gate_sigma * math.hypot(ep.std_m, self.h_std_m) + fp.gate_margin_m
        if innov > gate:
            if self._gated_since == math.inf:
                self._gated_since = t_s
            if t_s - self._gated_since < fp.gate_reset_s:
                self.reject(Reason.GATE)
                return
        self._gated_since = math.inf
        epochs.latched = False
        self.corr_east_m, self.corr_north_m = innov_e, innov_n
        self.corr_speed_mps = correction_speed_mps(innov, fp.blend_time_s, fp.min_correction_mps, fp.max_correction_mps)
        self.h_std_m = ep.std_m  # 3.5.3: replaced by the receiver's std
        self.t_applied_s = t_s
        self.reason = Reason.NONE

"""The fusion interface (3.5): what the engine asks of a fusion, and the fused pose both fusions share.

A fusion owns the output pose (east_m, north_m, yaw_rad in the plane), the
position correction it converges to (3.5.2), its error estimate and the
verdict on the last fix. The engine calls, in this order per speed step:
``predict`` (the DR increment), ``grow`` (what the input monitor adds), and per
validated epoch ``update``. Two implementations:

- :class:`rtkdr.core.paper_blend.PaperBlend`: the paper's heading and position blending (``fusion.method = paper``);
- :class:`rtkdr.core.ekf_fusion.EkfFusion`: an error-state Kalman filter (``fusion.method = ekf``, the default).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from typing import Final

from rtkdr.core.angles import wrap_pi
from rtkdr.core.calibrator import Calibrator
from rtkdr.core.config import Params
from rtkdr.core.dr import dr_step
from rtkdr.core.epochs import Epoch, EpochBuffer
from rtkdr.core.fusion import correction_step
from rtkdr.core.inputs import RateLimits
from rtkdr.core.odometry import Odometry
from rtkdr.core.types import Reason

NAN: Final = math.nan


class FusedPose:
    """What the engine needs from a fusion, and the state both share: the output pose, the correction being
    blended in, the verdict (see the module docstring).

    A base class, not a Protocol: compiled (rtkdr.compiled), the engine then reads the pose as C fields and
    calls the methods through the class's vtable; through a Protocol each was a Python attribute lookup.
    """

    def __init__(self, params: Params, calibrator: Calibrator, odometry: Odometry, epochs: EpochBuffer,
                 limits: RateLimits, rejections: Counter):
        self.params = p = params
        self.cal = calibrator
        self.odo = odometry
        self.epochs = epochs
        self.limits = limits
        self.rejections = rejections
        self._pos_fixes = frozenset(p.gnss.position_fixes)
        self._hdg_fixes = frozenset(p.gnss.heading_fixes)
        self._hdg_consistency = math.radians(p.fusion.heading_consistency_deg)
        self._min_heading_std = math.radians(p.error.min_heading_std_deg)
        self._heading_drift_rps = math.radians(p.error.heading_drift_dps)
        self._stale_yaw_rps = math.radians(p.error.stale_yaw_heading_dps)
        self._drift_on = p.drift.enabled
        self._max_corr_step_m = p.fusion.max_correction_step_m
        self.east_m = self.north_m = self.yaw_rad = NAN
        self.h_std_m = NAN  # position error without the correction still to blend in [m]
        self.heading_std_rad = math.radians(p.error.initial_heading_std_deg)
        self.corr_east_m = self.corr_north_m = 0.0  # 3.5.2: the correction the output converges to [m]
        self.corr_speed_mps = 0.0
        self.t_applied_s = -math.inf
        self.last_heading_epoch: Epoch | None = None
        self.reason = Reason.NO_HEADING
        self._consistent = 0  # consecutive consistent GPS headings
        self._heading_resid: deque[float] = deque(maxlen=p.error.heading_epochs)

    def reject(self, reason: Reason) -> None:
        """A fix not applied, for this reason (counted)."""
        self.reason = reason
        self.rejections[reason] += 1

    def start(self, ep: Epoch, heading_epoch: Epoch, t_s: float) -> None:
        """Initialisation (both fusions): the fix at its time, carried to now by the odometry since then."""
        odo = self.odo
        yaw_now = odo.yaw_now(heading_epoch.gps_yaw, heading_epoch.odo)
        de, dn = odo.since(ep.odo, yaw_now)
        self.east_m, self.north_m, self.yaw_rad = ep.east_m + de, ep.north_m + dn, yaw_now
        self.h_std_m = ep.std_m
        self.t_applied_s = t_s
        self.last_heading_epoch = heading_epoch
        self.reason = Reason.NONE

    def advance(self, dt_s: float, dist_2d_m: float, dyaw_rad: float) -> tuple[float, float]:
        """3.2 for the fused pose, then 3.5.2's linear convergence; returns the DR displacement (east_m, north_m)."""
        e0, n0 = self.east_m, self.north_m
        self.east_m, self.north_m, self.yaw_rad = dr_step(e0, n0, self.yaw_rad, dist_2d_m, dyaw_rad)
        d_east, d_north = self.east_m - e0, self.north_m - n0
        if self.corr_east_m or self.corr_north_m:  # 3.5.2: converge linearly
            de, dn = correction_step(self.corr_east_m, self.corr_north_m, self.corr_speed_mps, dt_s, self._max_corr_step_m)
            self.east_m += de
            self.north_m += dn
            self.corr_east_m -= de
            self.corr_north_m -= dn
        return d_east, d_north

    def position_usable(self, ep: Epoch, standstill: bool) -> bool:
        """3.5.2's first two conditions, for either fusion: a position fix type, and a moving car (at rest the
        position is held). A refused fix is counted with its reason."""
        if ep.fix not in self._pos_fixes:
            self.reject(Reason.FIX_TYPE)
            return False
        if standstill:
            self.reject(Reason.STANDSTILL)
            return False
        return True

    def heading_residual(self, h: Epoch, prev: Epoch) -> bool:
        """Is the GPS heading at ``h`` consistent with ``prev``'s carried forward by the odometry? (counts the run
        of consistent headings and keeps their residuals, whose spread is the GPS heading's error)."""
        resid = wrap_pi(h.gps_yaw - (prev.gps_yaw + (h.odo.yaw_rad - prev.odo.yaw_rad)))
        if abs(resid) < self._hdg_consistency:
            self._consistent += 1
            self._heading_resid.append(resid)  # the spread of the headings that are used, not of rejected ones
            return True
        self._consistent = 0
        return False

    def latency_measurement(self, t_s: float) -> None:
        """The clock-offset regression has a new estimate (only the Kalman fusion uses it as a measurement)."""

    def end_step(self, t_s: float) -> None:
        """An output step is complete (the Kalman fusion's smoother record takes it)."""

    def bridged_gap(self, dt_s: float) -> None:
        """The step just predicted spanned a gap of the speed sensor of dt_s [s] (``vehicle.max_gap_s`` exceeded):
        what the fixes after it show is the gap's unobserved motion, not a calibration error (the Kalman fusion
        decouples its calibration; the paper's blend learns only from validated epochs, none of which now spans it)."""

    # ------------------------------------------------------------------ what each fusion implements
    def initialise(self, ep: Epoch, heading_epoch: Epoch, t_s: float, still_total_s: float) -> None:
        raise NotImplementedError

    def predict(self, dt_s: float, dist_2d_m: float, dyaw_rad: float, yaw_fresh: bool, standstill: bool, still_s: float) -> None:
        raise NotImplementedError

    def grow(self, d_heading_rad: float, d_pos_m: float) -> None:
        raise NotImplementedError

    def update(self, ep: Epoch, heading_epoch: Epoch | None, t_s: float, standstill: bool, imu_seen: bool) -> None:
        raise NotImplementedError

    def calibration_std(self) -> tuple[float, float]:
        """1-sigma of the yaw-rate offset [rad/s] and of the wheel scale [1]."""
        raise NotImplementedError

    def errors(self, t_s: float) -> tuple[float, float]:
        """(horizontal 1-sigma without the correction still to blend in [m], heading 1-sigma [rad]) at t_s."""
        raise NotImplementedError

    def settled(self) -> bool:
        """The online calibrations have converged."""
        raise NotImplementedError

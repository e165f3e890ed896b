"""3.4's online calibrations: yaw-rate offset, IMU mount pitch, wheel scale, and the GNSS latency.

One binary I-controller each (:mod:`rtkdr.core.calibration`), their baselines,
the warm start from a saved calibration, and the corrections the Kalman fusion
makes to them. Nothing outside writes the controllers' internals: it calls the
methods here.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Final

from rtkdr.core.calibration import BinaryIController, drift_sign, mount_sign, scale_sign
from rtkdr.core.angles import wrap_pi
from rtkdr.core.config import Params
from rtkdr.core.fmath import isfinite
from rtkdr.core.types import Calibration  # noqa: F401  (a record: rtkdr.core.types; re-exported here)

if TYPE_CHECKING:
    from rtkdr.core.epochs import Epoch
    from rtkdr.core.odometry import Odometry

WARM_START_STEPS: Final = 4  # a carried-over calibration restarts with this many minimum steps
MAX_DRIFT_BASES: Final = 512  # bounds the drift baseline buffer whatever the GNSS rate


class Calibrator:
    """The four controllers (``drift``, ``mount``, ``scale``, ``latency``: their ``value`` is the estimate, SI)."""

    def __init__(self, params: Params, cal: Calibration):
        self.params = p = params
        deg = math.radians
        self.drift = BinaryIController(
            cal.yaw_offset_rps, deg(p.drift.step_init_dps), deg(p.drift.step_min_dps), deg(p.drift.step_max_dps), deg(p.drift.max_offset_dps)
        )
        self.mount = BinaryIController(
            cal.mount_pitch_rad, deg(p.mount.step_init_deg), deg(p.mount.step_min_deg), deg(p.mount.step_max_deg), deg(p.mount.max_deg)
        )
        self.scale = BinaryIController(
            cal.wheel_scale, p.scale.step_init_frac, p.scale.step_min_frac, p.scale.step_max_frac, p.scale.max_error_frac, center=1.0
        )
        self.latency = BinaryIController(
            cal.gnss_latency_s, p.latency.step_init_s, p.latency.step_min_s, p.latency.step_max_s, p.latency.max_abs_s
        )
        self.learned = cal.learned
        if cal.learned:  # a calibrated car: keep what was learned, refine with fine steps
            for ctrl, flips in ((self.drift, p.drift.settled_flips), (self.mount, p.mount.settled_flips),
                                (self.scale, p.scale.settled_flips), (self.latency, 0)):
                ctrl.step = min(ctrl.step, WARM_START_STEPS * ctrl.step_min)
                ctrl.flips = flips
        self._drift_bases: deque[Epoch] = deque(maxlen=MAX_DRIFT_BASES)  # trusted heading epochs of the drift baseline
        self._drift_t = -math.inf  # time of the last drift update
        self._mount_base: Epoch | None = None
        self._scale_base: Epoch | None = None
        self.mount_fix_seen = False  # a fix good enough for the mount angle (mount.fixes) has been seen

    def calibration(self) -> Calibration:
        """The learned sensor errors now."""
        return Calibration(self.drift.value, self.mount.value, self.scale.value, self.latency.value, learned=True)

    # ------------------------------------------------------------------ beyond the controllers
    def observe_offset_at_rest(self, yaw_raw_rps: float, k: float) -> None:
        """At rest the raw yaw rate is the offset: low-pass toward it with gain ``k`` (beyond the paper)."""
        if self.params.drift.enabled:
            self.drift.value += (yaw_raw_rps - self.drift.value) * (1.0 if k > 1.0 else k)

    def correct(self, d_offset_rps: float, d_scale: float, d_latency_s: float) -> float:
        """The Kalman fusion's corrections, each kept within its controller's limit; returns the latency change [s]."""
        latency_before = self.latency.value
        for ctrl, d in ((self.drift, d_offset_rps), (self.scale, d_scale), (self.latency, d_latency_s)):
            lo, hi = ctrl.center - ctrl.limit, ctrl.center + ctrl.limit
            v = ctrl.value + d
            ctrl.value = lo if v < lo else hi if v > hi else v
        return self.latency.value - latency_before

    def forget_bases(self, mount_only: bool = False) -> None:
        """GNSS not trusted: the learning baselines restart (the mount's alone for the Kalman fusion)."""
        self._mount_base = None
        if not mount_only:
            self._drift_bases.clear()
            self._scale_base = None

    def settled(self) -> bool:
        """The paper fusion's test: the offset and scale controllers have reversed often enough."""
        p = self.params
        return (not p.drift.enabled or self.drift.settled(p.drift.settled_flips)) and (
            not p.scale.enabled or self.scale.settled(p.scale.settled_flips)
        )

    def notes(self, imu_seen: bool) -> list[str]:
        """Why a calibration was not learned, in words for the run summary (empty when all were)."""
        p, notes = self.params, []
        if p.mount.enabled and self.mount.updates == 0:
            if not imu_seen:
                why = "no IMU samples"
            elif not self.mount_fix_seen:
                why = f"it needs heights from fix types {', '.join(map(str, p.mount.fixes))} (mount.fixes) and this drive had none"
            else:
                why = f"less than mount.window_m = {p.mount.window_m:g} m of trusted RTK heights"
            notes.append(f"mount pitch not learned ({why}): the slope uses the calibration it started with")
        return notes

    # ------------------------------------------------------------------ 3.4
    def learn_drift(self, h: Epoch) -> None:
        """3.4.1: compare GPS and sensor heading changes; step the offset every ``window_s``.

        The comparison spans up to ``baseline_s`` of trusted heading epochs (a
        sliding baseline): the GPS heading noise divides by the baseline, so a
        longer one gives a cleaner sign than consecutive short windows.
        """
        dp = self.params.drift
        if not dp.enabled:
            return
        bases = self._drift_bases
        if bases and h.t_s - bases[-1].t_s > 3.0 * dp.window_s:
            bases.clear()  # a gap in trusted headings: start a new baseline
        bases.append(h)
        while h.t_s - bases[0].t_s > dp.baseline_s:
            bases.popleft()
        base = bases[0]
        if h.t_s - base.t_s < dp.window_s or h.t_s - self._drift_t < dp.window_s:
            return
        if h.odo.dist_m - base.odo.dist_m >= dp.min_distance_m:
            d_gps = wrap_pi(h.gps_yaw - base.gps_yaw)
            d_sensor = h.odo.yaw_rad - base.odo.yaw_rad
            self.drift.update(drift_sign(d_sensor, d_gps))
            self._drift_t = h.t_s

    def learn_latency(self, h: Epoch, odometry: Odometry) -> None:
        """Receiver latency (beyond the paper): while accelerating, a late fix shows a speed behind the wheels'.

        The GNSS speed fitted at the middle epoch is compared with the wheel speed
        there (odometry distance differenced over the fit window); with a residual
        latency r the GNSS speed reads v - a r, so sign((v_wheel - v_gnss) a) steps r.
        Multiplying by the sign of a cancels a wheel-scale residual between
        acceleration and braking.
        """
        lp = self.params.latency
        if not (lp.enabled and lp.paper_controller):
            return
        if self.params.scale.enabled and not self.scale.settled(self.params.scale.settled_flips):
            return  # a wheel-scale error reads as latency while accelerating: wait until the scale has settled
        d = lp.speed_window_s  # wheel speed over [t - d, t + d], the one before over [t - 3d, t - d]
        after, mid, before = (odometry.at(h.t_s + k * d) for k in (1, -1, -3))
        if after is None or mid is None or before is None:
            return
        # horizontal speeds (the GNSS speed is horizontal): chords of the 2D odometry
        v_wheel = math.hypot(after.east_m - mid.east_m, after.north_m - mid.north_m) / (2 * d)
        v_before = math.hypot(mid.east_m - before.east_m, mid.north_m - before.north_m) / (2 * d)
        accel = (v_wheel - v_before) / (2 * d)
        if abs(accel) < lp.min_accel_mps2 or v_wheel < self.params.validation.min_speed_mps:
            return
        diff = v_wheel - h.gps_speed
        self.latency.update(1 if diff * accel > 0 else -1)

    def learn_mount(self, ep: Epoch, imu_seen: bool) -> None:
        """3.4.2: compare the DR climb with the GNSS height change over a window; step the mount angle."""
        mp = self.params.mount
        if not (mp.enabled and imu_seen and self.params.slope.enabled):
            return
        if ep.fix not in mp.fixes or not isfinite(ep.up_m):
            self._mount_base = None
            return
        self.mount_fix_seen = True
        base = self._mount_base
        if base is None:
            self._mount_base = ep
            return
        if ep.odo.dist_m - base.odo.dist_m >= mp.window_m:
            self.mount.update(mount_sign(ep.odo.climb_m - base.odo.climb_m, ep.up_m - base.up_m))
            self._mount_base = ep

    def learn_scale(self, ep: Epoch) -> None:
        """Wheel scale: compare DR and GNSS chords over a nearly straight window."""
        sp = self.params.scale
        if not sp.enabled:
            return
        base = self._scale_base
        if base is None:
            self._scale_base = ep
            return
        path = ep.odo.dist_m - base.odo.dist_m
        if path < sp.window_m:
            return
        chord_dr = math.hypot(ep.odo.east_m - base.odo.east_m, ep.odo.north_m - base.odo.north_m)
        chord_gnss = math.hypot(ep.east_m - base.east_m, ep.north_m - base.north_m)
        if chord_dr >= sp.min_chord_frac * path:
            self.scale.update(scale_sign(chord_dr, chord_gnss))
        self._scale_base = ep

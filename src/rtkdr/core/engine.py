"""The push-style RTK-DR engine: one sample in at a time, the fused state out.

    engine = Engine(Params())
    for sample in samples:                # time-ordered
        out = engine.add(sample)          # a StepOutput after each speed sample
    engine.state()                        # the latest StepOutput at any time

The engine is a short orchestrator over its parts (docs/architecture.md):

- :class:`~rtkdr.core.inputs.InputMonitor`: every sample is admitted, checked and cleaned (docs/faults.md);
- :class:`~rtkdr.core.slope.RoadSlope` (3.1) and :class:`~rtkdr.core.odometry.Odometry` (3.2);
- :class:`~rtkdr.core.epochs.EpochBuffer`: the GNSS epochs, the GPS heading and the validation (3.2-3.3);
- :class:`~rtkdr.core.calibrator.Calibrator`: the online calibrations (3.4);
- a :class:`~rtkdr.core.fusion_api.FusedPose` (3.5): :class:`~rtkdr.core.ekf_fusion.EkfFusion` (default) or
  :class:`~rtkdr.core.paper_blend.PaperBlend`.

Every speed-sensor sample is one step (3.2): the wheel distance, scaled and
projected with the road slope, advances the odometry pose (pure DR, never
corrected; the source of the interval-DR increments) and the fused pose (the
output). A GNSS fix waits until the speed sensor has passed its time of
validity, so it is compared with DR at exactly that time (interpolated
odometry); then it joins the epoch buffer, is validated (3.3) and, trusted,
updates the fusion.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable
from typing import Any, Final

from rtkdr.core.angles import TWO_PI
from rtkdr.core.calibrator import Calibration, Calibrator
from rtkdr.core.config import Params
from rtkdr.core.ekf_fusion import EkfFusion
from rtkdr.core.epochs import Epoch, EpochBuffer
from rtkdr.core.fmath import isfinite
from rtkdr.core.fusion_api import FusedPose
from rtkdr.core.gnss_chords import MAX_PENDING_FIXES
from rtkdr.core.inputs import BAD_FIX, SLOPE_FROZEN, InputMonitor
from rtkdr.core.monitor import Flag
from rtkdr.core.odometry import Odometry
from rtkdr.core.paper_blend import PaperBlend
from rtkdr.core.slope import RoadSlope, displacement_2d_m
from rtkdr.core.smoother import Smoothed, SmootherRecord, smooth
from rtkdr.core.types import (
    GNSS_BENIGN_REASONS,
    GnssPosition,
    Imu,
    Mode,
    Reason,
    Status,
    StepOutput,
    Stream,
    WheelSpeed,
    WheelSpeeds,
    WheelTicks,
    YawRate,
)

__all__ = ["Calibration", "Engine"]

NAN: Final = math.nan
MAX_SENSOR_RATE_HZ: Final = 200.0  # sizes the pose history ring: history_s x this many poses
PRE_INIT_MIN_CHORD_M: Final = 0.05  # fixes closer than this give no course before initialisation
PRE_INIT_MAX_HELD_M: Final = 0.3  # before any course, the first fix is shown while the car moved less than this
_new_step = tuple.__new__  # StepOutput from its values in field order (see Engine.state)
# the output's labels as module constants: compiled, reading an enum member from its class is a Python lookup
_INIT, _GNSS, _BLEND, _DR = Mode.INIT, Mode.GNSS, Mode.BLEND, Mode.DR
_INITIALISING, _DR_ONLY, _FUSED, _CALIBRATING = Status.INITIALISING, Status.DR_ONLY, Status.FUSED, Status.CALIBRATING
_WHEELS: Final = Stream.WHEELS
_hypot: Final = math.hypot  # a static: compiled, math.hypot is looked up in the module at every call
BLEND_START_FACTOR: Final = 4.0  # mode blend starts when the remaining correction exceeds this x fusion.converged_m


class Engine:
    """Streaming RTK + DR estimator. All inputs SI, plane coordinates (see ``rtkdr``)."""

    def __init__(self, params: Params | None = None, calibration: Calibration | None = None, smoother: bool = False,
                 record_odometry: bool = False):
        """smoother: store what the RTS smoother's backward pass needs (offline runs; :meth:`smoothed`).
        record_odometry: keep every step's raw increments (:meth:`odometry_record`; the factor graph's input)."""
        self.params = p = params or Params()
        self.rejections: Counter[str] = Counter()  # counted per reason: samples ignored, fixes not applied
        self.inputs = InputMonitor(p, self.rejections)
        self.limits = self.inputs.limits
        self.odometry = Odometry(int(p.dr.history_s * MAX_SENSOR_RATE_HZ))
        self.road = RoadSlope(p.slope.enabled, p.slope.tau_s, p.slope.accel_ref_mps2, p.slope.disagreement_gain,
                              p.slope.whp_acc_tau_s)
        self.calibrator = Calibrator(p, calibration or Calibration())
        ekf_on = p.fusion.method != "paper"  # graph: the Kalman filter is the graph's front end (rtkdr.graph.causal)
        self.epochs = EpochBuffer(p, self.limits, widened=ekf_on, calibration_std=lambda: self.fusion.calibration_std())
        parts = (p, self.calibrator, self.odometry, self.epochs, self.limits, self.rejections)
        kalman = EkfFusion(*parts, clockmon=self.inputs.clockmon) if ekf_on else None
        self.fusion: FusedPose = kalman if kalman is not None else PaperBlend(*parts)
        self._kalman = kalman
        # the last fix decided on, for the step diagnostics (StepOutput.fix_*, gate_mahalanobis2; issue 27)
        self._fix_t, self._fix_std, self._fix_std_reported, self._gate_d2 = NAN, NAN, NAN, NAN
        self._record: SmootherRecord | None = None
        if smoother:
            if kalman is None:
                raise ValueError("the smoother needs the Kalman fusion (fusion.method = ekf), not fusion.method = paper")
            self._record = kalman.recorder = SmootherRecord()
        # per step, before any calibration: (t_s, dt_s, 2D distance / wheel scale [m], yaw-rate integral [rad],
        # turning time [s]: dt where the heading advances (yaw fresh, not at rest), else 0; standstill 1/0)
        self._odo_record: list[tuple[float, float, float, float, float, float]] | None = [] if record_odometry else None
        # per fix the fusion decided on: (receiver stamp t_s, 1 if refused for a reason against GNSS else 0,
        # the Kalman filter's inflation of its std^2 from its class's spread)
        self._fix_record: list[tuple[float, float, float]] | None = [] if record_odometry else None
        self._lat_s = p.gnss.latency_s
        self._wheel_latency_s = p.dr.wheel_latency_s
        self._lever = (p.gnss.lever_arm_x_m, p.gnss.lever_arm_y_m)
        self._pos_fixes = frozenset(p.gnss.position_fixes)
        self._ss_gyro_rps = math.radians(p.standstill.max_gyro_dps)
        # read at every step: kept as attributes (compiled, a Params field is a Python attribute lookup)
        self._ss_speed_mps = p.standstill.speed_mps
        self._ss_min_s = p.standstill.min_duration_s
        self._converged_m = p.fusion.converged_m
        # --- time and motion ---
        self._t = NAN  # the last step's time [s]; nan before the first
        self._started = False
        self._yaw_area_rad = 0.0  # inputs.yaw_area at the last step [rad]
        self._speed = 0.0
        self._reverse = False
        self._still_s = 0.0  # how long the car has been quiet
        self._standstill = False
        self._still_total_s = 0.0  # time spent at standstill so far (the offset observed at rest)
        # --- output ---
        self._init = False
        self._pre_fix: Epoch | None = None  # before initialisation: the last usable fix
        self._pre_course = NAN  # ... and the direction from the one before it
        self._settled = False  # calibration_settled(), once true
        self._blending = False  # the output is converging to a correction (mode blend), with hysteresis
        self._pending: deque[GnssPosition] = deque(maxlen=MAX_PENDING_FIXES)  # fixes waiting for the speed sensor
        self._dispatch: dict[type, Callable[[Any], StepOutput | None]] = {
            GnssPosition: self.add_gnss,
            WheelSpeed: self.add_wheel_speed,
            WheelSpeeds: self.add_wheel_speeds,
            WheelTicks: self.add_wheel_ticks,
            YawRate: self.add_yaw_rate,
            Imu: self.add_imu,
        }

    @property
    def imu_seen(self) -> bool:
        """An IMU sample reached the slope filter."""
        return self.road.imu_seen

    # ------------------------------------------------------------------ inputs
    def add(self, sample) -> StepOutput | None:
        """Feed any sample type; returns the new state after a speed-sensor sample, else None."""
        kind = type(sample)
        # the replay's types called directly: compiled, a C call rather than a bound method found in a dict
        if kind is WheelSpeed:
            return self.add_wheel_speed(sample)
        if kind is YawRate:
            return self.add_yaw_rate(sample)
        if kind is Imu:
            return self.add_imu(sample)
        if kind is GnssPosition:
            self.add_gnss(sample)
            return None
        return self._dispatch[kind](sample)

    def add_yaw_rate(self, s: YawRate) -> StepOutput | None:
        """Yaw rate after the input checks; returns a bridged step while the speed sensor is silent."""
        t = self.inputs.yaw_rate_sample(s, self.calibrator.drift.value)
        return None if t is None else self._bridge(t)

    def add_imu(self, s: Imu) -> StepOutput | None:
        """3.1 slope update, unless the IMU is saturated; returns a bridged step while the speed sensor is silent."""
        cal, road = self.calibrator, self.road
        checked = self.inputs.imu_sample(s, road.slope_rad + cal.mount.value, cal.drift.value)
        if checked is None:
            return None
        t, acc_seen = checked
        if acc_seen != SLOPE_FROZEN:
            t_s, ax, _, az, _, gy, _ = s  # the fields in order (compiled: no attribute lookups)
            if not (isfinite(gy) or isfinite(ax) and isfinite(az)):
                self.inputs.drop("imu: nan/inf", Flag.NAN_INPUT)
            elif road.update(t_s, ax, az, gy, acc_seen, self._standstill, cal.mount.value):
                self.inputs.imu_last_t = t
            else:
                self.rejections["imu: time not increasing"] += 1
        return self._bridge(t)

    def add_gnss(self, g: GnssPosition) -> None:
        """Queue a fix; it is processed once the speed sensor has passed its time of validity."""
        checked = self.inputs.gnss_sample(g, self._speed, self._gnss_latency_s())
        if checked is BAD_FIX:
            self._new_fix_record(g.t_s)
            self.fusion.reject(Reason.NAN)
        elif checked is not None:
            self._pending.append(checked)

    def add_wheel_speed(self, s: WheelSpeed) -> StepOutput | None:
        inputs = self.inputs
        t_s, speed_mps, reverse = s  # the fields in order (compiled: no attribute lookups)
        if not inputs.admit(_WHEELS, t_s):
            return None
        if not isfinite(speed_mps):
            inputs.drop("wheels: nan/inf speed", Flag.NAN_INPUT)
            return None
        return self._wheel_step(t_s - self._wheel_latency_s, speed_mps, reverse)

    def add_wheel_speeds(self, s: WheelSpeeds) -> StepOutput | None:
        """Four wheels: a single-wheel glitch is rebuilt from its axle partner (the input monitor)."""
        checked = self.inputs.wheel_speeds_sample(s, self.calibrator.drift.value)
        return None if checked is None else self._wheel_step(checked[0], checked[1], s.reverse)

    def add_wheel_ticks(self, s: WheelTicks) -> StepOutput | None:
        """Cumulative pulse counters -> distance (3.1: pulses x metres per pulse)."""
        checked = self.inputs.wheel_ticks_sample(s)
        return None if checked is None else self._step(*checked)

    def _wheel_step(self, t: float, v: float, reverse: bool) -> StepOutput | None:
        """A speed sample after the plausibility and dropout checks."""
        checked = self.inputs.wheel_speed_check(t, v, reverse)
        if checked is None:
            return None
        v_use, reverse, bridged = checked
        return self._step(t, v_use, reverse, None, bridged=bridged)

    def _bridge(self, t: float) -> StepOutput | None:
        """The speed sensor is silent: step on this yaw/IMU sample at the GNSS chord speed (else the last speed)."""
        v = self.inputs.bridge_speed(t, self._speed, self._reverse)
        return None if v is None else self._step(t, v, self._reverse, None, bridged=True, silent=True)

    # ------------------------------------------------------------------ the step
    def _step(self, t: float, v: float, reverse: bool, dist_m: float | None, bridged: bool = False,
              silent: bool = False) -> StepOutput | None:
        """The DR step with what the input monitor adds: a substitute for a stale yaw rate, the extra error growth,
        the clock check. bridged: the speed is not the sensor's (dropout or silence); silent: no speed sample at all.
        """
        inputs = self.inputs
        inputs.before_step(t, bridged, silent, self.calibrator.drift.value)
        dt = t - self._t if self._started else 0.0
        if self._init and dt > 0.0:
            d_heading, d_pos = inputs.extra_growth(t, dt, bridged)
            if d_heading or d_pos:
                self.fusion.grow(d_heading, d_pos)
        if not self._speed_step(t, v, reverse, dist_m):
            return None
        inputs.chords.clock_check(self._t, self.odometry, self._gnss_latency_s(), self._on_clock_pair)
        if self._init:
            self.fusion.end_step(self._t)
        return self.state()

    def _on_clock_pair(self) -> None:
        if self.epochs.trusted:  # a multipath ramp reads as a speed error: learn the latency from trusted GNSS only
            self.fusion.latency_measurement(self._t)

    def _speed_step(self, t: float, v: float, reverse: bool, dist_m: float | None) -> bool:
        """One real-time DR step (3.2) at a speed-sensor sample; then pending GNSS fixes. False: no step."""
        p = self.params
        if not self._started:
            self._started = True
            self._t, self._speed, self._reverse = t, v, reverse
            self.inputs.t_engine = t
            self._yaw_area_rad = self.inputs.yaw_area.at(t)
            self.odometry.start(t)
            self._process_pending()
            return True
        dt = t - self._t
        if not dt > 0.0:
            self.rejections["wheels: time not increasing"] += 1
            return False
        if dt > self.limits.max_gap_s:
            self.rejections["wheels: gap bridged"] += 1
        v_prev = self._speed
        self._t, self._speed, self._reverse = t, v, reverse
        self.inputs.t_engine = t
        road, cal = self.road, self.calibrator
        road.wheel_accel(v, v_prev, dt)
        # standstill: wheels (and the pitch gyro where there is one) quiet for a while
        still_v = self._ss_speed_mps
        if abs(v) < still_v and abs(v_prev) < still_v and abs(road.pitch_rate_rps) < self._ss_gyro_rps:
            self._still_s += dt
        else:
            self._still_s = 0.0
        self._standstill = self._still_s >= self._ss_min_s
        # distance: pulses, or the trapezoid of the speeds; scaled by the learned wheel scale
        dist = (dist_m if dist_m is not None else 0.5 * (v_prev + v) * dt) * cal.scale.value
        # yaw rate minus drift offset (3.2, 3.4.1): the samples' integral over the step, not the newest rate x dt
        yaw_area = self.inputs.yaw_area.at(t)
        d_yaw_raw = yaw_area - self._yaw_area_rad
        self._yaw_area_rad = yaw_area
        yaw_fresh = t - self.inputs.yaw_t_s <= self.limits.yaw_timeout_s
        if not yaw_fresh:
            self.rejections["yaw_rate: stale, heading held"] += 1
            dyaw = 0.0
        elif self._standstill:
            # the offset is observed directly at rest (issue: beyond the paper); heading held
            cal.observe_offset_at_rest(self.inputs.yaw_raw_rps, dt / p.drift.standstill_tau_s)
            dyaw = 0.0
        else:
            dyaw = d_yaw_raw - cal.drift.value * dt
        dist_2d = displacement_2d_m(dist, road.slope_rad)  # eq. (2)
        self.odometry.step(t, dist, dist_2d, road.slope_rad, dyaw)
        if self._odo_record is not None:
            turning = dt if yaw_fresh and not self._standstill else 0.0
            self._odo_record.append((t, dt, dist_2d / cal.scale.value, d_yaw_raw if yaw_fresh else 0.0, turning,
                                     1.0 if self._standstill else 0.0))
        if self._standstill:
            self._still_total_s += dt
        if self._init:
            self.fusion.predict(dt, dist_2d, dyaw, yaw_fresh, self._standstill, self._still_s)
            if dt > self.limits.max_gap_s:  # a bridged gap: nothing learned across it (issue 28)
                self.epochs.bridged_gap()
                self.fusion.bridged_gap(dt)
        self._process_pending()
        return True

    # ------------------------------------------------------------------ GNSS
    def _gnss_latency_s(self) -> float:
        """Receiver latency: the configured one plus what was learned; a fix stamped t is valid at t - this [s]."""
        return self._lat_s + self.calibrator.latency.value

    def _process_pending(self) -> None:
        t_now = self._t
        lat = self._gnss_latency_s()
        while self._pending and self._pending[0].t_s - lat <= t_now:
            self._process_fix(self._pending.popleft())

    def _process_fix(self, g: GnssPosition) -> None:
        """A fix at its time of validity: an epoch (3.2), the GPS heading and validation (3.3), then fusion (3.5)."""
        p, odometry, fusion = self.params, self.odometry, self.fusion
        t_fix = g.t_s - self._gnss_latency_s()
        odo = odometry.at(t_fix)
        self._new_fix_record(g.t_s)
        if odo is None:
            fusion.reject(Reason.TOO_OLD)
            return
        std = g.h_std_m if isfinite(g.h_std_m) else p.gnss.default_std_m(g.fix)
        std = max(std, p.gnss.min_std_m)
        self._fix_std, self._fix_std_reported = std, 1.0 if isfinite(g.h_std_m) else 0.0
        east, north = g.east_m, g.north_m
        if self._init:  # antenna -> reference point, with the heading at t_fix (before: see _try_initialise)
            east, north = self._reference_point(east, north, odometry.yaw_at_epoch(fusion.yaw_rad, odo))
        ep = Epoch(t_fix, east, north, g.up_m, int(g.fix), std, odo, self._reverse)
        ep.reported_std = isfinite(g.h_std_m)
        if not self.epochs.append(ep):
            self.rejections["gnss: time not increasing"] += 1
            return
        if self._init:
            # the fused heading at this epoch (never blended or learned from): validation may also replay from it;
            # and a standing car keeps its heading, so a standstill epoch can be a base once it moves off
            ep.dr_yaw = odometry.yaw_at_epoch(fusion.yaw_rad, odo)
            ep.dr_yaw_std = fusion.heading_std_rad
            ep.standing = self._standstill
        heading_epoch = self.epochs.fit_heading()
        self.epochs.validate(ep, self._t, self._init)
        if not self._init:
            self._try_initialise(ep, heading_epoch)
            return
        fusion.update(ep, heading_epoch, self._t, self._standstill, self.road.imu_seen)
        if self._kalman is not None:
            self._gate_d2 = self._kalman.gate_d2
        if self._fix_record is not None:
            inflation = self._kalman.gnss.inflation(ep) if self._kalman is not None else 1.0
            self._fix_record.append((g.t_s, 0.0 if fusion.reason in GNSS_BENIGN_REASONS else 1.0, inflation))

    def _new_fix_record(self, t_s: float) -> None:
        """A new fix is being decided on: the diagnostics of the one before are forgotten (issue 27)."""
        self._fix_t, self._fix_std, self._fix_std_reported, self._gate_d2 = t_s, NAN, NAN, NAN
        self.epochs.clear_record()
        if self._kalman is not None:
            self._kalman.gate_d2 = NAN

    def _try_initialise(self, ep: Epoch, heading_epoch: Epoch | None) -> None:
        """Initialisation: a GNSS position and a GPS heading (needs motion).

        Until the heading is known the output position is the last usable fix
        (mode still ``init``, no heading), carried forward by the distance driven
        since along the course of the last two fixes; its error the receiver's
        std plus that distance. A parked car has a position from its first fix.
        """
        if ep.fix in self._pos_fixes:
            prev, self._pre_fix = self._pre_fix, ep
            if prev is not None and math.hypot(ep.east_m - prev.east_m, ep.north_m - prev.north_m) > PRE_INIT_MIN_CHORD_M:
                self._pre_course = math.atan2(ep.north_m - prev.north_m, ep.east_m - prev.east_m)
        if heading_epoch is None or ep.fix not in self._pos_fixes:
            self.fusion.reject(Reason.NO_HEADING)
            return
        # the epochs so far are antenna positions (no heading to turn the lever arm by): moved to the reference
        # point with the heading the fusion starts from, carried to each by the odometry
        odometry = self.odometry
        yaw_now = odometry.yaw_now(heading_epoch.gps_yaw, heading_epoch.odo)
        for e in self.epochs.epochs:
            e.east_m, e.north_m = self._reference_point(e.east_m, e.north_m, odometry.yaw_at_epoch(yaw_now, e.odo))
        self.fusion.initialise(ep, heading_epoch, self._t, self._still_total_s)
        self._init = True

    def _reference_point(self, east_m: float, north_m: float, yaw_rad: float) -> tuple[float, float]:
        """An antenna position [m] moved to the reference point by the lever arm, turned by the vehicle's grid yaw
        (unchanged without a lever arm: no trigonometry per fix)."""
        lx, ly = self._lever
        if lx == 0.0 and ly == 0.0:
            return east_m, north_m
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        return east_m - (c * lx - s * ly), north_m - (s * lx + c * ly)

    # ------------------------------------------------------------------ outputs
    def smoothed(self) -> Smoothed:
        """The RTS smoother's backward pass over everything so far (``Engine(..., smoother=True)``): one row per
        StepOutput since initialisation (the track's last rows)."""
        if self._record is None:
            raise ValueError("this engine stores nothing for the smoother: build it with Engine(..., smoother=True)")
        return smooth(self._record)

    def odometry_record(self) -> list[tuple[float, float, float, float, float, float]]:
        """Every speed step's raw increments so far (``Engine(..., record_odometry=True)``): rows of (t_s, dt_s,
        2D distance before the wheel scale [m], yaw-rate integral before the offset [rad], turning time [s],
        standstill 1/0). The factor graph (rtkdr.graph) preintegrates them between its nodes."""
        if self._odo_record is None:
            raise ValueError("this engine records no odometry: build it with Engine(..., record_odometry=True)")
        return self._odo_record

    def fix_verdicts(self) -> list[tuple[float, float, float]]:
        """(receiver stamp t_s, 1.0 if the fusion refused the fix for a reason against GNSS, else 0.0, the factor
        its std^2 is inflated by from its class's spread (1.0 for the paper's blend)) of every fix the fusion
        decided on (``record_odometry=True``): the factor graph's front end (3.3)."""
        if self._fix_record is None:
            raise ValueError("this engine records no fixes: build it with Engine(..., record_odometry=True)")
        return self._fix_record

    def calibration(self) -> Calibration:
        """The learned sensor errors now."""
        return self.calibrator.calibration()

    def calibration_notes(self) -> list[str]:
        """Why a calibration was not learned, in words for the run summary (empty when all were)."""
        return self.calibrator.notes(self.road.imu_seen)

    def calibration_settled(self) -> bool:
        """The online calibrations have converged (once true, always true)."""
        if not self._settled and self._init:
            self._settled = self.fusion.settled()
        return self._settled

    def state(self) -> StepOutput:
        """The output and diagnostics after the last step (see :class:`StepOutput`)."""
        t = self._t
        fusion, cal, epochs = self.fusion, self.calibrator, self.epochs
        corr = _hypot(fusion.corr_east_m, fusion.corr_north_m)
        offset_std, scale_std = fusion.calibration_std()
        if not self._init:
            mode, status = _INIT, _INITIALISING
            e, n, h_std = self._pre_init_position(t)
            yaw = NAN
            heading_std = fusion.heading_std_rad
        else:
            e, n, yaw = fusion.east_m, fusion.north_m, (fusion.yaw_rad + math.pi) % TWO_PI - math.pi  # wrap_pi, inlined
            h_std0, heading_std = fusion.errors(t)
            h_std = _hypot(h_std0, corr)
            mode, status = self._mode(t, corr)
        # positional, in StepOutput's field order (names in the comments): the keyword constructor of a
        # NamedTuple is a Python-level function, a fifth of a compiled step (tests/test_core_parts.py checks the order)
        return _new_step(StepOutput, (
            t, e, n, yaw, self._speed, h_std, mode, status,  # t_s east_m north_m yaw_rad speed_mps h_std_m mode status
            self.road.slope_rad, cal.drift.value, cal.mount.value, cal.scale.value,  # slope offset mount scale
            epochs.error_m, epochs.trusted, fusion.reason, heading_std, corr,  # validation trusted reason heading corr
            self._standstill, self._reverse, self.inputs.faults(t, self._init, fusion.reason, self.road.imu_seen),
            epochs.threshold_m, self._gnss_latency_s(), offset_std, scale_std,  # threshold latency offset_std scale_std
            self._fix_t, self._fix_std, self._fix_std_reported,  # fix_t_s fix_std_m fix_std_reported
            epochs.base_kind, epochs.base_age_s, epochs.base_east_m, epochs.base_north_m, epochs.base_yaw_rad,  # validation_base_*
            epochs.fit_points, epochs.fit_span_s, epochs.distance_m, epochs.error_fused_m,  # fit_points fit_span distance fused
            epochs.base_fused_yaw_rad,  # validation_base_fused_yaw_rad
            epochs.window_passed, epochs.window_len, self._gate_d2,  # passed window gate_mahalanobis2
            NAN, NAN,  # graph_residual_sigma graph_weight: the causal graph's (rtkdr.graph.causal) to fill in
        ))

    def _mode(self, t: float, corr_m: float) -> tuple[Mode, Status]:
        """What the output rests on now (an initialised engine)."""
        if t - self.fusion.t_applied_s > self.limits.gnss_timeout_s:
            return _DR, _DR_ONLY
        # hysteresis: a blend starts above BLEND_START_FACTOR x converged_m and ends below converged_m (the
        # filter's small correction at every fix made the mode flip several times a second)
        converged = self._converged_m
        self._blending = corr_m > (converged if self._blending else BLEND_START_FACTOR * converged)
        status = _FUSED if self.calibration_settled() else _CALIBRATING
        return (_BLEND if self._blending else _GNSS), status

    def _pre_init_position(self, t: float) -> tuple[float, float, float]:
        """Before initialisation: the last usable fix carried forward along the course of the last two fixes (no
        heading yet); with no course yet, shown only while the car has hardly moved (a held position would jump
        when the next fix comes). (east_m, north_m, h_std_m), nan when there is none."""
        pre = self._pre_fix
        if pre is None:
            return NAN, NAN, NAN
        moved = self.odometry.dist_m - pre.odo.dist_m
        course = self._pre_course
        if not ((isfinite(course) or moved <= PRE_INIT_MAX_HELD_M) and t - pre.t_s <= self.limits.gnss_timeout_s):
            return NAN, NAN, NAN
        e, n = pre.east_m, pre.north_m
        if isfinite(course):
            e += moved * math.cos(course)
            n += moved * math.sin(course)
            e, n = self._reference_point(e, n, course + (math.pi if self._reverse else 0.0))  # the course: the heading, reversed when backing
        return e, n, pre.std_m + moved

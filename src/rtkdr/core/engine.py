"""The push-style RTK-DR engine: one sample in at a time, the fused state out.

    engine = Engine(Params())
    for sample in samples:                # time-ordered
        out = engine.add(sample)          # a StepOutput after each speed sample
    engine.state()                        # the latest StepOutput at any time

How the paper's sections fit together here:

- Every speed-sensor sample is one step (3.2): the wheel distance, scaled and
  projected with the road slope (3.1, updated at the IMU rate), advances two
  poses with the yaw rate minus its drift offset: the *odometry* pose (pure DR,
  never corrected; the source of the interval-DR increments) and the *fused*
  pose (the output).
- A GNSS fix waits until the speed sensor has passed its time of validity,
  so it is compared with DR at exactly that time (interpolated odometry).
  Then (3.3) it joins the epoch ring buffer with its interval increment, the
  5-point heading is fitted at the middle epoch, interval DR is replayed from
  an older epoch to give the validation error, and the trust decision is taken.
  While trusted, the calibrations learn (3.4: yaw-rate offset, mount angle,
  wheel scale), the GPS heading is blended in (3.5.1) and the fix becomes a
  correction that the output converges to linearly (3.5.2). The error estimate
  (3.5.3) grows with distance and heading error and is reset to the receiver's
  std when a fix is applied.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass

from rtkdr.core.angles import TWO_PI, wrap_pi
from rtkdr.core.calibration import BinaryIController, drift_sign, mount_sign, scale_sign
from rtkdr.core.config import Params
from rtkdr.core import ekf
from rtkdr.core.dr import Increment, OdoPose, PoseHistory, dr_step, relative_increment
from rtkdr.core.monitor import (
    FLAG_SEPARATOR,
    ClockOffsetMonitor,
    DropoutMonitor,
    EventFlags,
    Flag,
    Limits,
    StreamClock,
    YawMonitor,
    repair_wheels,
    wheel_outliers,
)
from rtkdr.core.fusion import (
    blended_heading_std_rad,
    correction_speed_mps,
    correction_step,
    grow_h_std_m,
    heading_blend_ratio,
)
from rtkdr.core.slope import accel_weight, complementary_slope_rad, slope_from_accel_rad
from rtkdr.core.types import (
    Fix,
    GnssPosition,
    Imu,
    Mode,
    Status,
    StepOutput,
    WheelSpeed,
    WheelSpeeds,
    WheelTicks,
    YawRate,
)
from rtkdr.core.validation import HeadingFit, fit_heading, interval_dr_error_m, trusted

NAN = math.nan
INF = math.inf
MAX_SENSOR_RATE_HZ = 200.0  # sizes the pose history ring: history_s x this many poses
MAX_PENDING_FIXES = 32  # fixes waiting for the speed sensor to pass their time
PRE_INIT_MIN_CHORD_M = 0.05  # fixes closer than this give no course before initialisation
PRE_INIT_MAX_HELD_M = 0.3  # before any course, the first fix is shown while the car moved less than this
STILL_DISTANCE_M = 0.01  # driven less than this since an epoch: it validates without a heading
FLAG_REFRESH_S = 0.05  # time-out fault flags are re-evaluated at least this often [s]
MAX_DRIFT_BASES = 512  # bounds the drift baseline buffer whatever the GNSS rate
PERIODS_FOR_TIMEOUT = 2.5  # a stream is stale after this many of its own periods (or its configured time-out, if longer)
PERIODS_FOR_JUMP = 4.0  # a fixed-rate stream silent this many periods (or monitor.time_jump_s) has a gap
LIMITS_REFRESH_GAPS = 16  # a stream's period-derived limits are refreshed every this many samples
TICK_SPEED_WINDOW_S = 0.2  # wheel-tick speed (not distance) over this long: a tick is centimetres
BLEND_START_FACTOR = 4.0  # mode blend starts when the remaining correction exceeds this x fusion.converged_m
DISAGREEMENT_SHARE = 0.5  # h_std >= this x the recent disagreement of self-consistent fixes with the output
DISAGREEMENT_TAU_S = 10.0  # ... which decays with this time constant once they agree again
CLOCK_PAIR_STD_S = 0.05  # 1-sigma of one clock-offset regression estimate, before its pairs' overlap is counted
EKF_FIX_CLASS = {4: "fixed", 5: "float"}  # others: "other" (single, DGNSS, ...)
WARM_START_STEPS = 4  # a carried-over calibration restarts with this many minimum steps
STREAMS = ("gnss", "speed sample", "yaw rate", "imu")  # stream names in rejection reasons and time guards
REGULAR_STREAMS = frozenset(("speed sample", "yaw rate", "imu"))  # fixed-rate sensors: a gap in them is a time jump
DROP_REASON = {  # the rejection text of a sample dropped by its stream's time guard
    Flag.NAN_INPUT: "nan/inf or implausible time stamp",
    Flag.DUPLICATE: "time not increasing",  # the same stamp again: the reason the engine always gave
    Flag.OUT_OF_ORDER: "out of order (older than the last sample)",
    Flag.TIME_JUMP: "time jumped (back: dropped until time passes again; far ahead: until a second stamp confirms)",
}


@dataclass(frozen=True)
class Calibration:
    """Learned sensor errors (SI): what ``--save-calib`` persists between drives."""

    yaw_offset_rps: float = 0.0
    mount_pitch_rad: float = 0.0
    wheel_scale: float = 1.0
    gnss_latency_s: float = 0.0  # receiver latency estimated on top of gnss.latency_s
    learned: bool = False  # True when carried over from a previous drive: learning starts with fine steps


class Reason:
    """Why a GNSS fix was not applied (``gnss_reject_reason``; counted in ``Engine.rejections``)."""

    FIX_TYPE = "fix type not usable"
    NOT_TRUSTED = "validation: interval DR disagrees"
    STD = "receiver std above DR error"
    GATE = "innovation gate"
    TOO_OLD = "fix older than the pose history"
    NAN = "nan/inf in fix"
    NO_HEADING = "waiting for a GPS heading"
    STANDSTILL = "standstill: position held"
    LATCH = "after a jump: large correction waits for longer consistency"


GNSS_BENIGN_REASONS = frozenset(("", Reason.FIX_TYPE, Reason.STD, Reason.TOO_OLD, Reason.NAN, Reason.NO_HEADING, Reason.STANDSTILL))
"""Reasons a fix is not applied that say nothing against GNSS (every other reason raises ``gnss-rejected``)."""


class _Epoch:
    """One GNSS epoch in the interval-DR ring buffer (3.2, 3.3)."""

    __slots__ = ("t_s", "east_m", "north_m", "up_m", "fix", "std_m", "odo", "reverse", "inc", "gps_yaw", "gps_speed", "usable_heading", "dr_yaw", "standing", "reported_std", "gps_yaw_std", "fit_span_s")

    def __init__(self, t_s, east_m, north_m, up_m, fix, std_m, odo: OdoPose, reverse: bool):
        self.t_s = t_s
        self.east_m = east_m
        self.north_m = north_m
        self.up_m = up_m
        self.fix = fix
        self.std_m = std_m
        self.odo = odo
        self.reverse = reverse
        self.inc = Increment(0.0, 0.0, 0.0)  # from the previous epoch to this one
        self.gps_yaw = NAN  # vehicle grid yaw from the 5-point fit centred here
        self.gps_speed = NAN  # fitted horizontal speed [m/s]
        self.gps_yaw_std = NAN  # 1-sigma of gps_yaw from the fixes' std and the fitted span [rad]
        self.fit_span_s = NAN  # time spanned by the fit that gave gps_yaw [s]
        self.dr_yaw = NAN  # fused heading at this epoch (validation only)
        self.standing = False  # the car was standing still at this epoch
        self.reported_std = False  # std_m came from the receiver (not a per-fix default)
        self.usable_heading = False


class Engine:
    """Streaming RTK + DR estimator. All inputs SI, plane coordinates (see ``rtkdr``)."""

    def __init__(self, params: Params | None = None, calibration: Calibration | None = None):
        self.params = p = params or Params()
        cal = calibration or Calibration()
        deg = math.radians
        # --- parameters converted to SI once ---
        self._lat_s = p.gnss.latency_s
        self._lever = (p.gnss.lever_arm_x_m, p.gnss.lever_arm_y_m)
        self._std_default = {
            Fix.SINGLE: p.gnss.std_single_m,
            Fix.DGNSS: p.gnss.std_dgnss_m,
            Fix.RTK_FLOAT: p.gnss.std_float_m,
            Fix.RTK_FIXED: p.gnss.std_fixed_m,
        }
        self._pos_fixes = frozenset(p.gnss.position_fixes)
        self._hdg_fixes = frozenset(p.gnss.heading_fixes)
        self._mount_fixes = frozenset(p.mount.fixes)
        self._hdg_consistency = deg(p.fusion.heading_consistency_deg)
        self._max_heading_noise = deg(p.validation.max_heading_noise_deg)
        self._max_heading_std = deg(p.validation.max_heading_std_deg)
        self._heading_drift_rps = deg(p.error.heading_drift_dps)
        self._stale_yaw_rps = deg(p.error.stale_yaw_heading_dps)
        self._min_heading_std = deg(p.error.min_heading_std_deg)
        self._yaw_timeout = p.dr.yaw_rate_timeout_s
        # the parameters of the per-step path, looked up once (the step runs at 100 Hz)
        self._max_gap_s = p.vehicle.max_gap_s
        self._time_guard = (p.monitor.max_abs_time_s, p.monitor.time_jump_s, p.monitor.time_outlier_s)
        self._time_jump_s = p.monitor.time_jump_s
        self._wheel_timeout_s = p.monitor.wheel_timeout_s
        self._bridge_period_s = 1.0 / p.monitor.bridge_rate_hz
        self._gnss_timeout_s = p.gnss.timeout_s
        self._max_epoch_gap_s = p.gnss.max_epoch_gap_s
        self._gap_limit = {name: p.monitor.time_jump_s for name in STREAMS}  # a fixed-rate stream's gap [s]
        self._converged_m = p.fusion.converged_m
        self._max_corr_step_m = p.fusion.max_correction_step_m
        self._whp_tau_s = p.slope.whp_acc_tau_s
        self._still_speed_mps = p.standstill.speed_mps
        self._still_min_s = p.standstill.min_duration_s
        self._still_offset_tau_s = p.drift.standstill_tau_s
        self._drift_on = p.drift.enabled
        self._dist_frac = p.error.distance_error_frac
        self._dist_frac_settled = p.error.calibrated_distance_error_frac
        self._scale_settled_flips = p.scale.settled_flips
        self._wheel_lat = p.dr.wheel_latency_s  # outputs are stamped with the instant they describe
        self._yaw_lat = p.dr.yaw_rate_latency_s
        self._ss_gyro = deg(p.standstill.max_gyro_dps)
        # --- the Kalman fusion (core/ekf.py); None: the paper's blend (fusion.method = paper) ---
        self._ekf_on = p.fusion.method == "ekf"
        self._P: list[list[float]] | None = None  # covariance, from initialisation on
        kp = p.ekf
        self._q_pos = kp.pos_noise_m2_per_m
        self._q_yaw = deg(kp.yaw_noise_dps) ** 2
        # drift.enabled / scale.enabled / latency.enabled = false freeze the state (no variance: never learned)
        self._q_offset = deg(kp.offset_walk_dps) ** 2 if p.drift.enabled else 0.0
        self._q_scale = kp.scale_walk_frac ** 2 if p.scale.enabled else 0.0
        self._q_latency = kp.latency_walk_s ** 2 if p.latency.enabled else 0.0
        self._corr_time = {"fixed": kp.corr_time_fixed_s, "float": kp.corr_time_float_s, "other": kp.corr_time_other_s}
        self._inflation = {"fixed": 1.0, "float": 1.0, "other": 1.0}  # observed spread / claimed, per fix class
        self._applied_t = {"fixed": -math.inf, "float": -math.inf, "other": -math.inf}
        self._ekf_gated_since = math.inf  # first of an unbroken run of gated, validation-trusted fixes
        self._refused_since = math.inf  # first of an unbroken run of usable fixes not applied (any reason)
        self._latency_t = -math.inf  # last latency measurement from the clock regression
        self._mount_fix_seen = False  # a fix good enough for the mount angle (mount.fixes) has been seen
        self._blending = False  # the output is converging to a correction (mode blend), with hysteresis
        self._disagree_m, self._disagree_t = 0.0, 0.0  # recent GNSS-vs-output disagreement (a decaying peak) [m], [s]
        self._hdg_prev: _Epoch | None = None  # the last GPS heading the filter compared (non-overlapping fits)
        self._still_total_s = 0.0  # time spent at standstill so far (the offset observed at rest)
        self._still_offset_var = deg(kp.standstill_offset_std_dps) ** 2
        # --- calibrations (3.4) ---
        self._drift = BinaryIController(
            cal.yaw_offset_rps, deg(p.drift.step_init_dps), deg(p.drift.step_min_dps), deg(p.drift.step_max_dps), deg(p.drift.max_offset_dps)
        )
        self._mount = BinaryIController(
            cal.mount_pitch_rad, deg(p.mount.step_init_deg), deg(p.mount.step_min_deg), deg(p.mount.step_max_deg), deg(p.mount.max_deg)
        )
        self._scale = BinaryIController(
            cal.wheel_scale, p.scale.step_init_frac, p.scale.step_min_frac, p.scale.step_max_frac, p.scale.max_error_frac, center=1.0
        )
        self._latency = BinaryIController(
            cal.gnss_latency_s, p.latency.step_init_s, p.latency.step_min_s, p.latency.step_max_s, p.latency.max_abs_s
        )
        self._cal_learned = cal.learned
        if cal.learned:  # a calibrated car: keep what was learned, refine with fine steps
            for ctrl, flips in ((self._drift, p.drift.settled_flips), (self._mount, p.mount.settled_flips),
                                (self._scale, p.scale.settled_flips), (self._latency, 0)):
                ctrl.step = min(ctrl.step, WARM_START_STEPS * ctrl.step_min)
                ctrl.flips = flips
        # --- time and sensors ---
        self._t: float | None = None
        self._speed = 0.0
        self._reverse = False
        self._ticks: tuple[float, float, float, float] | None = None
        self._tick_window: deque[tuple[float, float]] = deque()  # (t, cumulative signed tick distance) for the speed
        self._tick_dist = 0.0
        self._yaw_raw = NAN
        self._yaw_t = -math.inf
        self._imu_t: float | None = None
        self.imu_seen = False
        self._pitch_rate = 0.0
        self._slope = 0.0
        self._whp_acc = 0.0
        self._still_s = 0.0
        self._standstill = False
        # --- odometry (pure DR) and history ---
        self._odo_e = self._odo_n = self._odo_yaw = 0.0
        self._dist = 0.0
        self._climb = 0.0
        self._history = PoseHistory(int(p.dr.history_s * MAX_SENSOR_RATE_HZ))
        # --- fused output ---
        self._init = False
        self._pre_fix: _Epoch | None = None  # before initialisation: the last usable fix
        self._settled = False  # calibration_settled(), once true
        self._faults, self._faults_n, self._faults_reason, self._faults_t = "", -1, None, -math.inf  # _faults_now() cache
        self._pre_course = NAN  # ... and the direction from the one before it
        self._e = self._n = self._yaw = NAN
        self._h_std = NAN
        self._heading_std = deg(p.error.initial_heading_std_deg)
        self._corr_e = self._corr_n = 0.0
        self._corr_speed = 0.0
        self._t_applied = -math.inf
        self._t_heading = -math.inf
        self._dist_heading = 0.0
        # --- GNSS epochs and validation (3.3) ---
        self._pending: deque[GnssPosition] = deque(maxlen=MAX_PENDING_FIXES)
        self._epochs: deque[_Epoch] = deque(maxlen=p.validation.ring_epochs)
        self._errors: deque[float] = deque(maxlen=p.validation.consecutive_epochs)
        self._thresholds: deque[float] = deque(maxlen=p.validation.consecutive_epochs)
        self._val_error = NAN
        self._trusted = False
        self._heading_resid: deque[float] = deque(maxlen=p.error.heading_epochs)
        self._consistent = 0
        self._last_heading_epoch: _Epoch | None = None
        self._drift_bases: deque[_Epoch] = deque(maxlen=MAX_DRIFT_BASES)  # trusted heading epochs of the drift baseline (3.4.1)
        self._drift_t = -math.inf  # time of the last drift update
        self._mount_base: _Epoch | None = None
        self._scale_base: _Epoch | None = None
        self._gated_since = math.inf
        self._latched = False  # a validation failure happened: GNSS must return to DR before it is applied
        self._trusted_since = math.inf  # when the current run of trusted epochs began
        self._reason = Reason.NO_HEADING
        self.rejections: Counter[str] = Counter()  # counted per reason: samples ignored, fixes not applied
        # --- fault monitor (rtkdr.core.monitor, docs/faults.md) ---
        self._lim = Limits.of(p.monitor)
        self._clocks = {name: StreamClock() for name in STREAMS}
        self._yawmon = YawMonitor()
        self._dropout = DropoutMonitor()
        self._clockmon = ClockOffsetMonitor()
        self._events = EventFlags()
        self._imu_lat = p.dr.imu_latency_s
        self._track_m = p.vehicle.track_width_m
        self._axle_diff = (0.0, 0.0)  # last good right-minus-left wheel speed, front and rear axle [m/s]
        self._wheel_t = -math.inf  # time of the last real (not bridged) speed-sensor step
        self._yaw_sensor_t = -math.inf  # time of the last yaw rate from the sensor itself
        self._yaw_subst_t = -math.inf  # time the yaw rate was last taken from the wheels/gyro
        self._imu_last_t = -math.inf
        self._imu_sat_until = -math.inf  # slope update frozen until then (saturation)
        self._imu_acc = NAN  # longitudinal acceleration the IMU saw last (inf at a rail) [m/s^2]
        self._imu_acc_t = -math.inf
        self._gnss_t = -math.inf  # last accepted fix (time of validity)
        self._gnss_recent: deque[tuple[float, float, float]] = deque(maxlen=MAX_PENDING_FIXES)  # (t, e, n) for chord speeds
        self._gnss_speed = NAN  # GNSS chord speed over ~monitor.clock_window_s [m/s]
        self._gnss_speed_t = -math.inf
        self._gnss_step_speed = NAN  # fix-to-fix GNSS speed (the dropout check's witness) [m/s]
        self._gnss_step_t = -math.inf
        self._clock_queue: deque[GnssPosition] = deque(maxlen=MAX_PENDING_FIXES)  # fixes waiting for the clock check
        self._clock_base: deque[tuple[float, float, float, OdoPose]] = deque(maxlen=MAX_PENDING_FIXES)
        self._t_bridge = -math.inf  # last bridging step (speed sensor silent)
        self._bridged_since = math.inf  # first step of the current bridged stretch (dropout or silence)
        self._wheel_clock_suspect_s = 0.0  # the speed stream jumped forwards this much and has not jumped back
        self._dispatch = {
            GnssPosition: self.add_gnss,
            WheelSpeed: self.add_wheel_speed,
            WheelSpeeds: self.add_wheel_speeds,
            WheelTicks: self.add_wheel_ticks,
            YawRate: self.add_yaw_rate,
            Imu: self.add_imu,
        }

    # ------------------------------------------------------------------ inputs
    def add(self, sample) -> StepOutput | None:
        """Feed any sample type; returns the new state after a speed-sensor sample, else None."""
        return self._dispatch[type(sample)](sample)

    def add_yaw_rate(self, s: YawRate) -> StepOutput | None:
        """Yaw rate after the spike and stuck checks; returns a bridged step while the speed sensor is silent."""
        if not self._admit("yaw rate", s.t_s):
            return None
        t = s.t_s - self._yaw_lat
        r = s.yaw_rate_rps
        if not math.isfinite(r):
            self._drop("yaw rate: nan/inf", Flag.NAN_INPUT)
            return self._bridge(t)
        ym, lim = self._yawmon, self._lim
        stuck = ym.update_stuck(t, r, r - self._drift.value, lim)
        if ym.is_spike(t, r, lim):
            self._drop("yaw rate: spike replaced by the last good value", Flag.YAW_SPIKE)
            if not math.isfinite(ym.good):
                return self._bridge(t)  # nothing good yet to replace it with
            r = ym.good
        else:
            ym.accept(t, r)
        self._yaw_sensor_t = t
        alt = ym.alternative(t, lim) if stuck else NAN
        if math.isfinite(alt):
            # frozen raw values while the wheels/gyro turn: take the yaw rate from them (offset-free + the offset DR removes)
            self._drop("yaw rate: stuck, taken from the wheels/gyro", Flag.YAW_STUCK)
            r = alt + self._drift.value
            self._yaw_subst_t = t
        elif stuck:
            self._drop("yaw rate: stuck, no wheels/gyro to replace it", Flag.YAW_STUCK)
        self._yaw_raw = r
        self._yaw_t = t
        return self._bridge(t)

    def add_imu(self, s: Imu) -> StepOutput | None:
        """3.1 slope update, unless the IMU is saturated; returns a bridged step while the speed sensor is silent."""
        if not self._admit("imu", s.t_s):
            return None
        t = s.t_s - self._imu_lat
        cfg = self._lim.cfg
        ax, az, gy = s.acc_x_mps2, s.acc_z_mps2, s.gyro_y_rps
        ax_ok, az_ok, gy_ok = math.isfinite(ax), math.isfinite(az), math.isfinite(gy)
        acc_ok = ax_ok and az_ok
        acc_seen = NAN
        rail, gyro_rail = cfg.imu_acc_rail_mps2, self._lim.imu_gyro_rail_rps
        if acc_ok:
            # the acceleration the accelerometers see along the road (their slope removed): the slope filter's
            # weight and the dropout check's witness (a rail reads as a violent acceleration)
            phi = self._slope + self._mount.value
            acc_seen = ax * math.cos(phi) - az * math.sin(phi)
            self._imu_acc = math.inf if (abs(ax) >= rail or abs(az) >= rail) else acc_seen
            self._imu_acc_t = t
        # a finite axis at a rail (non-finite axes are counted below, not taken as a rail)
        if (rail <= abs(ax) < INF or rail <= abs(s.acc_y_mps2) < INF or rail <= abs(az) < INF
                or gyro_rail <= abs(s.gyro_x_rps) < INF or gyro_rail <= abs(gy) < INF or gyro_rail <= abs(s.gyro_z_rps) < INF):
            # clipped at a rail: the samples around it are clipped vibration too, so the slope is frozen for a while
            self._imu_sat_until = t + cfg.imu_saturation_hold_s
            self._drop("imu: saturated (slope update frozen)", Flag.IMU_SATURATED)
            return self._bridge(t)
        if t < self._imu_sat_until:
            self._drop("imu: after a saturation (slope update frozen)", Flag.IMU_SATURATED)
            return self._bridge(t)
        if math.isfinite(s.gyro_z_rps):
            dt = t - self._yawmon.gyro_t
            self._yawmon.gyro_rate(t, s.gyro_z_rps, dt if 0 < dt <= cfg.imu_timeout_s else 0.0,
                                   self._yaw_raw - self._drift.value, self._yaw_ok(t), self._lim)
        if not (acc_ok and gy_ok) and (ax_ok or az_ok or gy_ok):
            # the slope filter falls back on what is left (gyro only, or accelerometers only): counted, not silent
            self._drop("imu: nan/inf in acc_x/acc_z/gyro_y (the rest used)", Flag.NAN_INPUT)
        if self._slope_update(s, acc_ok, gy_ok, acc_seen):
            self._imu_last_t = t
        return self._bridge(t)

    def _slope_update(self, s: Imu, acc_ok: bool, gyro_ok: bool, acc_seen: float) -> bool:
        """3.1: update the road slope from acc_x, acc_z and the pitch gyro (-gyro_y); False if the sample is unusable.

        acc_ok / gyro_ok: acc_x and acc_z / gyro_y are finite; acc_seen: the acceleration along the road the
        accelerometers see, their slope removed [m/s^2] (nan without them).
        """
        p = self.params.slope
        if not (gyro_ok or acc_ok):
            self._drop("imu: nan/inf", Flag.NAN_INPUT)
            return False
        self.imu_seen = True
        pitch_rate = -s.gyro_y_rps if gyro_ok else 0.0
        self._pitch_rate = pitch_rate
        t_prev, self._imu_t = self._imu_t, s.t_s  # a constant IMU latency only shifts the slope by its lag: ignored
        if not p.enabled or t_prev is None:
            if p.enabled and acc_ok:
                self._slope = slope_from_accel_rad(s.acc_x_mps2, s.acc_z_mps2, 0.0, self._mount.value)
            return True
        dt = s.t_s - t_prev
        if dt <= 0.0:
            self.rejections["imu: time not increasing"] += 1
            return False
        if acc_ok:
            # acc_seen reacts at once when the car starts to accelerate, before the low-passed whpAcc does
            whp = 0.0 if self._standstill else self._whp_acc  # at rest the wheels see no acceleration
            # and while whpAcc still lags behind what the IMU sees, the accelerometer slope is wrong: lean on the gyro
            acc_mag = max(abs(whp), abs(acc_seen)) + p.disagreement_gain * abs(acc_seen - whp)
            a = accel_weight(dt, acc_mag, p.tau_s, p.accel_ref_mps2)
            slope_acc = slope_from_accel_rad(s.acc_x_mps2, s.acc_z_mps2, whp, self._mount.value)
        else:
            a, slope_acc = 0.0, 0.0
        self._slope = complementary_slope_rad(self._slope, slope_acc, pitch_rate, dt, a)
        return True

    def add_gnss(self, g: GnssPosition) -> None:
        """Queue a fix; it is processed once the speed sensor has passed its time of validity."""
        if not self._admit("gnss", g.t_s):
            return
        cfg = self._lim.cfg
        lim_m = cfg.max_plane_coord_m
        if not (math.isfinite(g.east_m) and math.isfinite(g.north_m) and abs(g.east_m) <= lim_m and abs(g.north_m) <= lim_m
                and _finite_number(g.fix)):
            self._reject(Reason.NAN)
            self._events.raise_(Flag.NAN_INPUT, self._now())
            return
        std_ok = 0.0 <= g.h_std_m <= lim_m  # False for nan too; a std beyond any plane's range is no std either
        if not (math.isfinite(g.up_m) and std_ok):
            # an unusable height or std is unknown, not an error in the position (the fix type's default std is used:
            # an absurd std squared overflowed the filter's variances)
            if not std_ok and math.isfinite(g.h_std_m):
                self.rejections["gnss: implausible std (the fix type's default used)"] += 1
            g = g._replace(up_m=g.up_m if math.isfinite(g.up_m) else NAN, h_std_m=g.h_std_m if std_ok else NAN)
        if g.t_s < self._clocks["gnss"].last_t:  # an older fix: only the epoch logic sees it (and counts it)
            self._pending.append(g)
            return
        recent = self._gnss_recent
        if recent and (g.east_m, g.north_m) == recent[-1][1:] and abs(self._speed) > cfg.gnss_frozen_speed_mps:
            # a receiver never repeats a position to the last digit while the car moves: a frozen solution
            self._drop("gnss: frozen position while moving", Flag.GNSS_FROZEN)
            return
        t_fix = g.t_s - self._gnss_latency_s()
        self._gnss_t = t_fix
        if g.fix in self._pos_fixes:
            self._gnss_chord_speed(t_fix, g.east_m, g.north_m)
        self._pending.append(g)
        self._clock_queue.append(g)

    def add_wheel_speed(self, s: WheelSpeed) -> StepOutput | None:
        if not self._admit("speed sample", s.t_s):
            return None
        v = s.speed_mps
        if not math.isfinite(v):
            self._drop("wheel speed: nan/inf", Flag.NAN_INPUT)
            return None
        return self._wheel_step(s.t_s - self._wheel_lat, v, s.reverse)

    def add_wheel_speeds(self, s: WheelSpeeds) -> StepOutput | None:
        """Four wheels: a single-wheel glitch is rebuilt from its axle partner; feeds the wheel-difference yaw rate."""
        if not self._admit("speed sample", s.t_s):
            return None
        t = s.t_s - self._wheel_lat
        lim = self._lim
        wheels = (s.fl_mps, s.fr_mps, s.rl_mps, s.rr_mps)
        yaw_now = self._yaw_raw - self._drift.value
        bad = wheel_outliers(wheels, yaw_now, self._track_m, lim)
        if bad:
            fixed = repair_wheels(wheels, bad, self._axle_diff) if len(bad) < len(wheels) else None
            if fixed is None:
                self._drop("wheel speeds: nan/inf", Flag.NAN_INPUT)
                return None
            nonfinite = any(not math.isfinite(wheels[i]) for i in bad)
            self._drop("wheel speeds: one wheel rebuilt from its axle partner", Flag.NAN_INPUT if nonfinite else Flag.WHEEL_GLITCH)
            wheels = fixed
        else:
            self._axle_diff = (wheels[1] - wheels[0], wheels[3] - wheels[2])
        fl, fr, rl, rr = wheels
        dt = t - self._yawmon.alt_t
        self._yawmon.wheel_rate(t, rl, rr, s.reverse, self._track_m, dt if 0 < dt <= lim.cfg.wheel_timeout_s else 0.0,
                                yaw_now, self._yaw_ok(t) and not bad, lim)
        src = self.params.vehicle.speed_source
        if src == "rear":
            v = 0.5 * (rl + rr)
        elif src == "front":
            v = 0.5 * (fl + fr)
        else:
            v = 0.25 * (fl + fr + rl + rr)
        return self._wheel_step(t, v, s.reverse)

    def add_wheel_ticks(self, s: WheelTicks) -> StepOutput | None:
        """Cumulative pulse counters -> distance (3.1: pulses x metres per pulse)."""
        if not self._admit("speed sample", s.t_s):
            return None
        vp = self.params.vehicle
        ticks = (s.fl_ticks, s.fr_ticks, s.rl_ticks, s.rr_ticks)
        if not all(math.isfinite(x) for x in ticks):
            self._drop("wheel ticks: nan/inf", Flag.NAN_INPUT)
            return None
        if vp.ticks_per_rev <= 0 or vp.wheel_circumference_m <= 0:
            raise ValueError("wheel ticks need vehicle.ticks_per_rev and vehicle.wheel_circumference_m")
        prev, self._ticks = self._ticks, ticks
        t = s.t_s - self._wheel_lat
        if prev is None or self._t is None:
            return self._step(t, 0.0, s.reverse, 0.0)
        deltas = [b - a for a, b in zip(prev, ticks)]
        if vp.ticks_wrap > 0:  # counters wrap: take the shortest way round
            half = 0.5 * vp.ticks_wrap
            deltas = [(d + half) % vp.ticks_wrap - half for d in deltas]
        chosen = {"rear": deltas[2:], "front": deltas[:2]}.get(vp.speed_source, deltas)
        dist = abs(sum(chosen) / len(chosen)) * vp.wheel_circumference_m / vp.ticks_per_rev
        reverse = s.reverse or sum(chosen) < 0
        dt = t - self._t
        if reverse:
            dist = -dist
        # one tick is centimetres: at 100 Hz the per-step speed jumps by metres per second, and its derivative
        # (whpAcc, 3.1) would drive the slope filter. The speed is taken over the last TICK_SPEED_WINDOW_S instead;
        # the distance stays exact, step by step.
        window = self._tick_window
        self._tick_dist += dist
        window.append((t, self._tick_dist))
        while len(window) > 2 and t - window[1][0] >= TICK_SPEED_WINDOW_S:
            window.popleft()
        t0, d0 = window[0]
        speed = (self._tick_dist - d0) / (t - t0) if t > t0 else (dist / dt if dt > 0 else 0.0)
        if abs(dist / dt if dt > 0 else 0.0) > self._lim.cfg.max_speed_mps:
            self._drop("wheel ticks: implausible speed", Flag.WHEEL_GLITCH)
            window.pop()
            self._tick_dist -= dist
            return None
        return self._step(t, speed, reverse, dist)


    # ------------------------------------------------------------------ fault monitor (docs/faults.md)
    def _now(self) -> float:
        """The engine's time for event flags (inf before the first step: pinned when first shown)."""
        return self._t if self._t is not None else math.inf

    def _drop(self, reason: str, flag: str) -> None:
        """Count a dropped or replaced sample and raise its flag."""
        self.rejections[reason] += 1
        self._events.raise_(flag, self._now())

    def _admit(self, stream: str, t_s: float) -> bool:
        """The stream's time guard: nan, duplicate, out-of-order and backwards-jumped samples are dropped and counted."""
        clock = self._clocks[stream]
        flag = clock.check(t_s, *self._time_guard)
        if flag is None:
            if clock.n_gaps % LIMITS_REFRESH_GAPS == 0:
                self._refresh_limits(stream, clock.period_s)
            if clock.gap_s <= self._gap_limit[stream]:
                return True  # the common case: on time, no gap
        cfg = self._lim.cfg
        if flag is not None:
            if stream == "gnss" and t_s < clock.last_t:
                # an older fix goes on to the epoch logic, which counts it (fix older than the pose history / time not
                # increasing): flagged here, counted once there
                self._events.raise_(flag, self._now())
                return True
            self._drop(f"{stream}: {DROP_REASON[flag]}", flag)
            if flag == Flag.TIME_JUMP and stream == "speed sample":
                self._wheel_clock_suspect_s = 0.0  # the clock came back: the samples are on time again
            return False
        if stream in REGULAR_STREAMS and clock.gap_s > self._gap_limit[stream] and clock.gap_s != math.inf:
            # a fixed-rate sensor silent this long: its clock jumped forwards (or it restarted); the gap is bridged
            self._drop(f"{stream}: gap (time jumped forwards or the stream restarted)", Flag.TIME_JUMP)
            if stream == "speed sample":
                # its samples may now describe the car up to the gap earlier: their speed is suspect until it jumps back
                self._wheel_clock_suspect_s = clock.gap_s
        return True

    def _refresh_limits(self, stream: str, period_s: float) -> None:
        """Stale, gap and bridging limits follow each stream's own measured rate (issue 11: CAN at 5-100 Hz,
        GNSS at 0.5-20 Hz): the configured time-outs are floors, PERIODS_FOR_TIMEOUT periods the limit."""
        p = self.params
        k = PERIODS_FOR_TIMEOUT * period_s
        self._gap_limit[stream] = max(p.monitor.time_jump_s, PERIODS_FOR_JUMP * period_s)
        if stream == "speed sample":
            self._wheel_timeout_s = max(p.monitor.wheel_timeout_s, k)
            self._max_gap_s = max(p.vehicle.max_gap_s, k)
        elif stream == "yaw rate":
            self._yaw_timeout = max(p.dr.yaw_rate_timeout_s, k)
        elif stream == "gnss":
            self._gnss_timeout_s = max(p.gnss.timeout_s, k)
            self._max_epoch_gap_s = max(p.gnss.max_epoch_gap_s, k)

    def _yaw_ok(self, t: float) -> bool:
        """The yaw-rate sensor is fresh, changing and not replaced: good enough to learn the alternative rates from."""
        ym = self._yawmon
        return (t - self._yaw_sensor_t <= self._yaw_timeout and t - self._yaw_subst_t > self._yaw_timeout and not ym.stuck
                and t - ym.same_since <= 0.5 * self._lim.cfg.yaw_stuck_s)

    def _gnss_chord_speed(self, t_fix: float, east_m: float, north_m: float) -> None:
        """GNSS speed over about monitor.clock_window_s (the chord of the fixes): the bridged speed's reference."""
        recent = self._gnss_recent
        window = self._lim.cfg.clock_window_s
        while recent and t_fix - recent[0][0] > 2.0 * window:
            recent.popleft()
        base = None
        for item in recent:
            if t_fix - item[0] >= window:
                base = item
        if recent and 0 < t_fix - recent[-1][0] <= self._max_epoch_gap_s:
            last = recent[-1]
            self._gnss_step_speed = math.hypot(east_m - last[1], north_m - last[2]) / (t_fix - last[0])
            self._gnss_step_t = t_fix
        recent.append((t_fix, east_m, north_m))
        if base is not None:
            self._gnss_speed = math.hypot(east_m - base[1], north_m - base[2]) / (t_fix - base[0])
            self._gnss_speed_t = t_fix

    def _fresh_gnss_speed(self, t: float) -> float:
        return self._gnss_speed if t - self._gnss_speed_t <= self._gnss_timeout_s else NAN

    def _fresh_gnss_step_speed(self, t: float) -> float:
        return self._gnss_step_speed if t - self._gnss_step_t <= self._gnss_timeout_s else NAN

    def _wheel_step(self, t: float, v: float, reverse: bool) -> StepOutput | None:
        """A speed sample after the plausibility and dropout checks."""
        if abs(v) > self._lim.cfg.max_speed_mps:
            self._drop("wheel speed: implausible", Flag.WHEEL_GLITCH)
            return None
        imu_fresh = t - self._imu_acc_t <= self._lim.cfg.imu_timeout_s
        # the IMU, where there is one, must not see the braking the wheels claim (a real hard stop it does see)
        imu_calm = not imu_fresh or abs(self._imu_acc) < 0.5 * self._lim.cfg.max_decel_mps2
        v_use, bridged = self._dropout.check(t, v, self._fresh_gnss_step_speed(t), imu_calm, self._lim)
        if bridged:
            self._drop("wheel speed: dropout bridged at the last speed", Flag.WHEEL_DROPOUT)
        reverse = reverse or v_use < 0.0
        return self._step(t, -abs(v_use) if reverse else v_use, reverse, None, bridged=bridged)

    def _bridge(self, t: float) -> StepOutput | None:
        """The speed sensor is silent: step on this yaw/IMU sample at the GNSS chord speed (else the last speed)."""
        if self._t is None or t - self._wheel_t <= self._wheel_timeout_s or t - self._t < self._bridge_period_s:
            return None
        self._t_bridge = t
        v_gnss = self._fresh_gnss_speed(t)
        v = math.copysign(v_gnss, -1.0 if self._reverse else 1.0) if math.isfinite(v_gnss) else self._speed
        self._drop("speed sensor silent: bridged step", Flag.WHEELS_STALE)
        return self._step(t, v, self._reverse, None, bridged=True, silent=True)

    def _step(self, t: float, v: float, reverse: bool, dist_m: float | None, bridged: bool = False,
              silent: bool = False) -> StepOutput | None:
        """The DR step with what the monitor adds: a substitute for a stale yaw rate, the extra error growth, the clock check.

        bridged: the speed is not the sensor's (dropout or silence); silent: no speed sample at all.
        """
        cfg = self._lim.cfg
        if not silent:
            self._wheel_t = t
        if not bridged:
            self._bridged_since = math.inf
        elif self._bridged_since == math.inf:
            self._bridged_since = t
        if self._t is not None and t - self._yaw_t > self._yaw_timeout:
            alt = self._yawmon.alternative(t, self._lim)
            if math.isfinite(alt):  # no yaw-rate sensor: the wheel difference / gyro keeps the heading going
                self._yaw_raw, self._yaw_t, self._yaw_subst_t = alt + self._drift.value, t, t
                self.rejections["yaw rate stale: taken from the wheels/gyro"] += 1
        dt = t - self._t if self._t is not None else 0.0
        if self._init and dt > 0.0:
            # 3.5.3 on top of the engine's growth: what the monitor's substitutes do not know
            d_heading = d_pos = 0.0
            if t - self._yaw_subst_t <= self._yaw_timeout:
                d_heading = self._lim.substitute_heading_rps * dt
            if bridged:
                d_pos += cfg.bridge_accel_mps2 * (t - self._bridged_since) * dt
            if self._wheel_clock_suspect_s > 0.0:  # speeds possibly late by the jump: off by up to accel x jump
                d_pos += cfg.bridge_accel_mps2 * self._wheel_clock_suspect_s * dt
            if self._P is not None:
                if d_heading:
                    ekf.grow_std(self._P, ekf.YAW, d_heading)
                if d_pos:
                    ekf.grow_std(self._P, ekf.E, d_pos)
                    ekf.grow_std(self._P, ekf.N, d_pos)
            else:
                self._heading_std += d_heading
                self._h_std += d_pos
        if not self._speed_step(t, v, reverse, dist_m):
            return None
        self._clock_check()
        return self.state()

    def _clock_check(self) -> None:
        """Fixes the speed sensor has passed: GNSS chord speed vs odometry chord speed -> clock-offset regression."""
        lat = self._gnss_latency_s()
        cfg = self._lim.cfg
        queue, bases = self._clock_queue, self._clock_base
        while queue and queue[0].t_s - lat <= self._t:
            g = queue.popleft()
            t_fix = g.t_s - lat
            odo = self._history.at(t_fix)
            if odo is None or g.fix not in self._pos_fixes:
                continue
            while bases and g.t_s - bases[0][0] > 2.0 * cfg.clock_window_s:
                bases.popleft()
            base = None
            for item in bases:
                if g.t_s - item[0] >= cfg.clock_window_s:
                    base = item
            bases.append((g.t_s, g.east_m, g.north_m, odo))
            if base is None:
                continue
            # both ends of the chord at the latency in use now (it may have changed since the base was stored)
            b = self._history.at(base[0] - lat)
            if b is None:
                continue
            dt = g.t_s - base[0]
            v_wheel = math.hypot(odo.east_m - b.east_m, odo.north_m - b.north_m) / dt
            v_gnss = math.hypot(g.east_m - base[1], g.north_m - base[2]) / dt
            if v_wheel >= cfg.alt_min_speed_mps and abs(v_wheel - v_gnss) <= cfg.clock_max_residual_mps:
                self._clockmon.add(0.5 * (g.t_s + base[0]) - lat, v_wheel, v_gnss, self._lim)
                if self._trusted:  # a multipath ramp reads as a speed error: learn the latency from trusted GNSS only
                    self._ekf_latency_update()

    def _ekf_latency_update(self) -> None:
        """The clock-offset regression (speeds while accelerating) as a measurement of the filter's latency state.

        Issue 11: positions alone cannot tell a late clock from a position offset at a steady speed; the speed
        comparison can. The regression remembers ~clock_tau_s of pairs, so each of its (overlapping) estimates
        is given the variance of one pair in that many; its pairs are re-expressed after each change
        (``ClockOffsetMonitor.shift``), so it always reports the residual.
        """
        P, resid = self._P, self._clockmon.offset_s
        cfg = self._lim.cfg
        if P is None or not self.params.latency.enabled or not math.isfinite(resid) or self._t - self._latency_t < cfg.clock_window_s:
            return
        self._latency_t = self._t  # once per window: the regression's estimates overlap by clock_tau_s / clock_window_s
        band = self.params.latency.deadband_s
        if abs(self._latency.value + resid) <= band:
            # a total latency this small is the regression's own bias (a few ms on simulated drives, more with an
            # unlearned mount angle): held at zero, so a late clock is learned and its noise is not
            resid = -self._latency.value
            if resid == 0.0:
                return
        r = (CLOCK_PAIR_STD_S ** 2) * cfg.clock_tau_s / cfg.clock_window_s

        h = [0.0] * ekf.N_STATES
        h[ekf.LATENCY] = 1.0
        dx = [0.0] * ekf.N_STATES
        ekf.scalar_update(P, h, r, resid, dx)
        self._inject(dx)

    def _fault_flags(self, t: float) -> str:
        """StepOutput.faults: the event flags still held plus the conditions that last."""
        cfg = self._lim.cfg
        flags = set(self._events.active(t, cfg.flag_hold_s))
        if self._t is not None:
            if t - self._gnss_t > self._gnss_timeout_s:
                flags.add(Flag.GNSS_STALE)
            if t - self._yaw_sensor_t > self._yaw_timeout:
                flags.add(Flag.YAW_STALE)
            if self._yawmon.stuck:
                flags.add(Flag.YAW_STUCK)
            if self.imu_seen and t - self._imu_last_t > cfg.imu_timeout_s:
                flags.add(Flag.IMU_SATURATED if t < self._imu_sat_until + cfg.imu_timeout_s else Flag.IMU_STALE)
            if t - self._wheel_t > cfg.wheel_timeout_s:
                flags.add(Flag.WHEEL_DROPOUT if self._dropout.held else Flag.WHEELS_STALE)
        if self._init and self._reason not in GNSS_BENIGN_REASONS:
            flags.add(Flag.GNSS_REJECTED)  # GNSS disagrees with DR (validation, gate, latch: whatever fusion calls it)
        if abs(self._clockmon.offset_s) > cfg.max_clock_offset_s:
            flags.add(Flag.CLOCK_OFFSET)
        return FLAG_SEPARATOR.join(sorted(flags))

    # ------------------------------------------------------------------ the step
    def _speed_step(self, t: float, v: float, reverse: bool, dist_m: float | None) -> bool:
        """One real-time DR step (3.2) at a speed-sensor sample; then pending GNSS fixes. False: no step."""
        if self._t is None:
            self._t, self._speed, self._reverse = t, v, reverse
            self._history.append(OdoPose(t, 0.0, 0.0, 0.0, 0.0, 0.0))
            self._process_pending()
            return True
        dt = t - self._t
        if not dt > 0.0:
            self.rejections["speed sample: time not increasing"] += 1
            return False
        if dt > self._max_gap_s:
            self.rejections["speed sensor gap bridged"] += 1
        v_prev = self._speed
        self._t, self._speed, self._reverse = t, v, reverse
        # whpAcc: the wheel speed differentiated, low-passed (3.1)
        acc_raw = (v - v_prev) / dt
        k = dt / self._whp_tau_s
        self._whp_acc += (acc_raw - self._whp_acc) * (1.0 if k > 1.0 else k)
        # standstill: wheels (and the pitch gyro where there is one) quiet for a while
        if abs(v) < self._still_speed_mps and abs(v_prev) < self._still_speed_mps and abs(self._pitch_rate) < self._ss_gyro:
            self._still_s += dt
        else:
            self._still_s = 0.0
        self._standstill = self._still_s >= self._still_min_s
        # distance: pulses, or the trapezoid of the speeds; scaled by the learned wheel scale
        scale = self._scale.value
        dist = (dist_m if dist_m is not None else 0.5 * (v_prev + v) * dt) * scale
        # yaw rate minus drift offset (3.2, 3.4.1)
        yaw_fresh = t - self._yaw_t <= self._yaw_timeout
        if not yaw_fresh:
            self.rejections["yaw rate stale: heading held"] += 1
            dyaw = 0.0
        elif self._standstill:
            # the offset is observed directly at rest (issue: beyond the paper); heading held
            kk = dt / self._still_offset_tau_s
            if self._drift_on:
                self._drift.value += (self._yaw_raw - self._drift.value) * (1.0 if kk > 1.0 else kk)
            dyaw = 0.0
        else:
            dyaw = (self._yaw_raw - self._drift.value) * dt
        cos_s = math.cos(self._slope)
        dist_2d = dist * cos_s  # eq. (2)
        self._climb += dist * math.sin(self._slope)
        self._dist += abs(dist)
        self._odo_e, self._odo_n, self._odo_yaw = dr_step(self._odo_e, self._odo_n, self._odo_yaw, dist_2d, dyaw)
        self._history.append(OdoPose(t, self._odo_e, self._odo_n, self._odo_yaw, self._dist, self._climb))
        if self._standstill:
            self._still_total_s += dt
        if self._init:
            e0, n0 = self._e, self._n
            self._e, self._n, self._yaw = dr_step(self._e, self._n, self._yaw, dist_2d, dyaw)
            d_east, d_north = self._e - e0, self._n - n0
            if self._corr_e or self._corr_n:  # 3.5.2: converge linearly
                de, dn = correction_step(self._corr_e, self._corr_n, self._corr_speed, dt, self._max_corr_step_m)
                self._e += de
                self._n += dn
                self._corr_e -= de
                self._corr_n -= dn
            if self._P is not None:
                self._ekf_predict(d_east, d_north, dist_2d, dt, yaw_fresh)
                self._process_pending()
                return True
            # 3.5.3: the error estimate grows
            if not self._standstill:
                # the residual offset error: at least the configured drift, more while the controller still moves
                offset_err = math.hypot(self._heading_drift_rps, self._drift.step) if self._drift_on else self._heading_drift_rps
                self._heading_std += offset_err * dt
            if not yaw_fresh:  # turning unobserved: the heading may be off by up to this rate
                self._heading_std += self._stale_yaw_rps * dt
            frac = self._dist_frac_settled if self._scale.flips >= self._scale_settled_flips else self._dist_frac
            self._h_std = grow_h_std_m(self._h_std, dist_2d, self._heading_std, frac)
        self._process_pending()
        return True

    def _ekf_predict(self, d_east: float, d_north: float, dist_2d: float, dt: float, yaw_fresh: bool) -> None:
        """The fused pose's covariance over one DR step (core/ekf.py).

        At rest the heading is held (no heading noise, the offset does not act) and, once the rate has been
        watched for drift.standstill_tau_s, the offset's variance is capped: it is observed directly.
        """
        P = self._P
        turning = yaw_fresh and not self._standstill
        if (self._drift_on and self._standstill and self._still_s >= self._still_offset_tau_s
                and P[ekf.OFFSET][ekf.OFFSET] > self._still_offset_var):
            ekf.set_variance(P, ekf.OFFSET, self._still_offset_var)
        ekf.predict(P, d_east, d_north, dt if turning else 0.0, self._q_pos * abs(dist_2d), self._q_yaw * dt if turning else 0.0,
                    self._q_offset * dt, self._q_scale * dt, self._q_latency * dt)
        if not yaw_fresh:  # turning unobserved: the heading may be off by up to this rate
            ekf.grow_std(P, ekf.YAW, self._stale_yaw_rps * dt)

    # ------------------------------------------------------------------ GNSS
    def _gnss_latency_s(self) -> float:
        """Receiver latency: the configured one plus what was learned; a fix stamped t is valid at t - this [s]."""
        return self._lat_s + self._latency.value

    def _process_pending(self) -> None:
        t_now = self._t
        lat = self._gnss_latency_s()
        while self._pending and self._pending[0].t_s - lat <= t_now:
            self._process_fix(self._pending.popleft())

    def _reject(self, reason: str) -> None:
        self._reason = reason
        self.rejections[reason] += 1

    def _process_fix(self, g: GnssPosition) -> None:
        p = self.params
        t_fix = g.t_s - self._gnss_latency_s()
        odo = self._history.at(t_fix)
        if odo is None:
            self._reject(Reason.TOO_OLD)
            return
        std = g.h_std_m if math.isfinite(g.h_std_m) else self._std_default.get(g.fix, p.gnss.std_single_m)
        std = max(std, p.gnss.min_std_m)
        east, north = g.east_m, g.north_m
        lx, ly = self._lever
        if (lx or ly) and self._init:  # antenna -> reference point, with the heading at t_fix
            yaw_fix = self._yaw - (self._odo_yaw - odo.yaw_rad)
            c, s = math.cos(yaw_fix), math.sin(yaw_fix)
            east -= c * lx - s * ly
            north -= s * lx + c * ly
        ep = _Epoch(t_fix, east, north, g.up_m, int(g.fix), std, odo, self._reverse)
        ep.reported_std = math.isfinite(g.h_std_m)
        epochs = self._epochs
        if epochs:
            prev = epochs[-1]
            if t_fix <= prev.t_s:
                self.rejections["gnss: time not increasing"] += 1
                return
            o0 = prev.odo
            ep.inc = relative_increment(o0.east_m, o0.north_m, o0.yaw_rad, odo.east_m, odo.north_m, odo.yaw_rad)
        epochs.append(ep)
        if self._init:
            # the fused heading at this epoch (never blended or learned from): validation also replays from it,
            # which catches a GNSS ramp whose own 5-point heading is tilted the same way as its positions; and a
            # standing car keeps its heading, so a standstill epoch can be a base once it moves off
            ep.dr_yaw = self._yaw - (self._odo_yaw - odo.yaw_rad)
            ep.standing = self._standstill
        heading_epoch = self._fit_heading()
        self._validate(ep)
        if not self._init:
            self._try_initialise(ep, heading_epoch)
            return
        if self._P is not None:
            # the filter learns offset, scale and latency from the fix itself; the mount angle (vertical) stays 3.4.2's
            if self._trusted:
                self._learn_mount(ep)
            else:
                self._mount_base = None
            self._ekf_update(ep)
            if heading_epoch is not None:
                self._last_heading_epoch = heading_epoch
                self._ekf_heading_update(heading_epoch)
            return
        if self._trusted:
            if heading_epoch is not None:
                self._learn_drift(heading_epoch)
                self._learn_latency(heading_epoch)
            self._learn_mount(ep)
            self._learn_scale(ep)
        else:
            self._drift_bases.clear()
            self._mount_base = self._scale_base = None
        if heading_epoch is not None:
            self._blend_heading(heading_epoch)
        self._blend_position(ep)

    def _fit_heading(self) -> _Epoch | None:
        """3.3.1: GPS heading at the middle of the newest epochs; returns that epoch if usable.

        The paper fits 5 fixes. Here (issue 11) the window reaches back from the newest fix until it holds
        ``fit_points`` fixes and its driven distance is long enough for the fixes' std
        (sqrt(2) std / span <= max_heading_noise_deg), within ``max_fit_s`` and ``max_fit_points``:
        at 10 Hz RTK that is the paper's 5 fixes, at 1 Hz with 3 m fixes it is up to 10 s of road.
        The heading's std (sqrt(2) std / span) is kept with it for validation and initialisation.
        """
        vp = self.params.validation
        if not self._ekf_on:
            return self._fit_heading_paper()
        epochs = self._epochs
        n_all = len(epochs)
        if n_all < 3:
            return None
        newest = epochs[-1]
        if newest.fix not in self._hdg_fixes:
            return None
        max_gap = self._max_epoch_gap_s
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
        return self._mark_heading(mid, fit)

    def _fit_heading_paper(self) -> _Epoch | None:
        """3.3.1 as the paper fusion has it: the last ``fit_points`` fixes, a reported std gating the heading noise."""
        vp = self.params.validation
        n = vp.fit_points
        epochs = self._epochs
        if len(epochs) < n:
            return None
        window = [epochs[i] for i in range(len(epochs) - n, len(epochs))]
        max_gap = self._max_epoch_gap_s
        if any(b.t_s - a.t_s > max_gap for a, b in zip(window, window[1:])):
            return None
        if any(e.fix not in self._hdg_fixes for e in window):
            return None
        fit = self._window_fit(window)
        mid = window[n // 2]
        if fit is None or (mid.reported_std and math.sqrt(2.0) * mid.std_m / fit.span_m > self._max_heading_noise):
            return None
        return self._mark_heading(mid, fit)

    def _window_fit(self, window: list[_Epoch]) -> HeadingFit | None:
        """3.3.1's quadratic fit through the window; None when the car is too slow or the span too short."""
        vp = self.params.validation
        fit = fit_heading([e.t_s for e in window], [e.east_m for e in window], [e.north_m for e in window])
        if not (fit.speed_mps >= vp.min_speed_mps and fit.span_m >= vp.min_baseline_m and math.isfinite(fit.course_rad)):
            return None
        return fit

    @staticmethod
    def _mark_heading(mid: _Epoch, fit: HeadingFit) -> _Epoch:
        """Store the fit's heading at its middle epoch. The course is the direction of travel; the vehicle's
        nose points the other way in reverse."""
        mid.gps_yaw = wrap_pi(fit.course_rad + (math.pi if mid.reverse else 0.0))
        mid.gps_speed = fit.speed_mps
        mid.usable_heading = True
        return mid

    def _validate(self, ep: _Epoch) -> None:
        """3.3 steps 3-5: replay interval DR from an older epoch's GPS pose; error; trust."""
        vp = self.params.validation
        base = None
        increments: list[Increment] = []
        # the newest GPS headings lag half a fit window (up to max_fit_s / 2 at low rates or with metre-level fixes)
        max_age = max(3.0 * vp.lookback_s, vp.max_fit_s) if self._ekf_on else 3.0 * vp.lookback_s
        for old in reversed(self._epochs):
            if old is ep:
                increments.append(old.inc)
                continue
            age = ep.t_s - old.t_s
            if age > max_age:
                break
            # a base needs a heading to replay from: a GPS one, the held DR one of a standstill epoch, or none
            # at all when the car has not moved since
            if age >= vp.lookback_s and (
                old.usable_heading or (old.standing and math.isfinite(old.dr_yaw)) or ep.odo.dist_m - old.odo.dist_m < STILL_DISTANCE_M
            ):
                base = old
                break
            increments.append(old.inc)
        if base is None:
            err = NAN
            thr = vp.max_error_m
        else:
            increments.reverse()  # oldest first; base.inc (into the base) is not replayed
            if base.usable_heading:
                yaws = [base.gps_yaw]
                if (not self._ekf_on or vp.replay_fused_heading) and math.isfinite(base.dr_yaw):
                    # paper fusion, optional: the fused heading too, keeping the worse (catches a ramp that tilts
                    # the GPS heading with it, but a wrong fused heading then refuses good GNSS for good)
                    yaws.append(base.dr_yaw)
            else:
                yaws = [base.dr_yaw if math.isfinite(base.dr_yaw) else 0.0]  # 0.0: no motion since, no rotation
            err = max(interval_dr_error_m(base.east_m, base.north_m, y, increments, ep.east_m, ep.north_m) for y in yaws)
            dist = ep.odo.dist_m - base.odo.dist_m
            # beyond the paper (issue 11): what the fixes' own errors allow, so metre-level fixes can agree
            # (their std, and the base heading's std over the replayed distance); RTK fixed keeps the paper's gate
            yaw_std = base.gps_yaw_std if base.usable_heading and math.isfinite(base.gps_yaw_std) else 0.0
            off_std, scale_std = self._dr_calibration_std()
            thr = vp.max_error_m + vp.error_per_m * dist
            if self._ekf_on:
                thr += vp.std_factor * math.hypot(ep.std_m, base.std_m) + dist * (
                    math.tan(min(yaw_std, 1.0)) + scale_std + 0.5 * off_std * (ep.t_s - base.t_s))
        self._val_error = err
        self._errors.append(err)
        self._thresholds.append(thr)
        was_trusted = self._trusted
        self._trusted = trusted(self._errors, self._thresholds, vp.consecutive_epochs)
        if self._trusted and not was_trusted:
            self._trusted_since = self._t
        if self._init and err > thr:
            # GNSS jumped or ramped away from DR: even once it is self-consistent again it must come back to
            # where DR says the car is (a multipath plateau is consistent with itself, not with DR)
            self._latched = True

    def _dr_calibration_std(self) -> tuple[float, float]:
        """DR's own uncertainty for validation (issue 11): the yaw-rate offset's std [rad/s] and the wheel scale's [1].

        An offset not yet learned bends the replayed interval DR by ~ distance x offset x time / 2: the threshold
        allows it, so a cold start with a large offset can still be validated (and the offset then learned).
        Zero for the paper's fusion, whose thresholds are the paper's.
        """
        if not self._ekf_on:
            return 0.0, 0.0
        P = self._P
        if P is None:
            kp = self.params.ekf
            learned = self._cal_learned
            return (math.radians(kp.calibrated_offset_std_dps if learned else kp.initial_offset_std_dps),
                    kp.calibrated_scale_std_frac if learned else kp.initial_scale_std_frac)
        return math.sqrt(P[ekf.OFFSET][ekf.OFFSET]), math.sqrt(P[ekf.SCALE][ekf.SCALE])

    def _try_initialise(self, ep: _Epoch, heading_epoch: _Epoch | None) -> None:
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
            self._reject(Reason.NO_HEADING)
            return
        # the fix at t_fix, carried to now by the odometry since then
        yaw_now = heading_epoch.gps_yaw + (self._odo_yaw - heading_epoch.odo.yaw_rad)
        de, dn = self._odo_since(ep.odo, yaw_now)
        self._e, self._n, self._yaw = ep.east_m + de, ep.north_m + dn, yaw_now
        self._h_std = ep.std_m
        if self._ekf_on:
            self._P = self._initial_covariance(ep, heading_epoch)
        self._init = True
        self._t_applied = self._t_heading = self._t
        self._dist_heading = self._dist
        self._last_heading_epoch = heading_epoch
        self._reason = ""

    def _initial_covariance(self, ep: _Epoch, heading_epoch: _Epoch) -> list[list[float]]:
        """The filter's covariance at initialisation: the fix's std, the GPS heading's std plus what an unknown
        offset turned the odometry since that epoch, and the calibrations' priors (cold or from a file)."""
        kp, deg = self.params.ekf, math.radians
        learned = self._cal_learned
        offset_std = deg(kp.calibrated_offset_std_dps if learned else kp.initial_offset_std_dps)
        if self._still_total_s >= self._still_offset_tau_s:
            offset_std = min(offset_std, deg(kp.standstill_offset_std_dps))  # watched at rest before moving off
        if not self.params.drift.enabled:
            offset_std = self._heading_drift_rps  # not learned: the configured residual, kept as a considered error
        scale_std = (kp.calibrated_scale_std_frac if learned else kp.initial_scale_std_frac) if self.params.scale.enabled else 0.0
        latency_std = (kp.calibrated_latency_std_s if learned else kp.initial_latency_std_s) if self.params.latency.enabled else 0.0
        since_s = max(self._t - heading_epoch.t_s, 0.0)
        yaw_std = math.hypot(heading_epoch.gps_yaw_std if math.isfinite(heading_epoch.gps_yaw_std) else self._heading_std,
                             offset_std * since_s)
        self._heading_std = yaw_std
        return ekf.diagonal((ep.std_m ** 2, ep.std_m ** 2, yaw_std ** 2, offset_std ** 2, scale_std ** 2, latency_std ** 2))

    def _odo_since(self, odo: OdoPose, yaw_now_fused: float) -> tuple[float, float]:
        """Displacement from the odometry pose ``odo`` to now, rotated into the fused frame [m]."""
        rot = yaw_now_fused - self._odo_yaw
        de, dn = self._odo_e - odo.east_m, self._odo_n - odo.north_m
        c, s = math.cos(rot), math.sin(rot)
        return c * de - s * dn, s * de + c * dn

    # ------------------------------------------------------------------ 3.4
    def _learn_drift(self, h: _Epoch) -> None:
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
            self._drift.update(drift_sign(d_sensor, d_gps))
            self._drift_t = h.t_s

    def _learn_latency(self, h: _Epoch) -> None:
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
        if self.params.scale.enabled and not self._scale.settled(self.params.scale.settled_flips):
            return  # a wheel-scale error reads as latency while accelerating: wait until the scale has settled
        d = lp.speed_window_s  # wheel speed over [t - d, t + d], the one before over [t - 3d, t - d]
        poses = [self._history.at(h.t_s + k * d) for k in (1, -1, -3)]
        if None in poses:
            return
        after, mid, before = poses
        # horizontal speeds (the GNSS speed is horizontal): chords of the 2D odometry
        v_wheel = math.hypot(after.east_m - mid.east_m, after.north_m - mid.north_m) / (2 * d)
        v_before = math.hypot(mid.east_m - before.east_m, mid.north_m - before.north_m) / (2 * d)
        accel = (v_wheel - v_before) / (2 * d)
        if abs(accel) < lp.min_accel_mps2 or v_wheel < self.params.validation.min_speed_mps:
            return
        diff = v_wheel - h.gps_speed
        self._latency.update(1 if diff * accel > 0 else -1)

    def _learn_mount(self, ep: _Epoch) -> None:
        """3.4.2: compare the DR climb with the GNSS height change over a window; step the mount angle."""
        mp = self.params.mount
        if not (mp.enabled and self.imu_seen and self.params.slope.enabled):
            return
        if ep.fix not in self._mount_fixes or not math.isfinite(ep.up_m):
            self._mount_base = None
            return
        self._mount_fix_seen = True
        base = self._mount_base
        if base is None:
            self._mount_base = ep
            return
        if ep.odo.dist_m - base.odo.dist_m >= mp.window_m:
            self._mount.update(mount_sign(ep.odo.climb_m - base.odo.climb_m, ep.up_m - base.up_m))
            self._mount_base = ep

    def _learn_scale(self, ep: _Epoch) -> None:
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
            self._scale.update(scale_sign(chord_dr, chord_gnss))
        self._scale_base = ep

    # ------------------------------------------------------------------ 3.5
    def _blend_heading(self, h: _Epoch) -> None:
        """3.5.1: blend a stable GPS heading into the DR heading."""
        fp = self.params.fusion
        prev = self._last_heading_epoch
        self._last_heading_epoch = h
        if prev is None or h.t_s - prev.t_s > self._max_epoch_gap_s * 2:
            self._consistent = 0
            return
        resid = wrap_pi(h.gps_yaw - (prev.gps_yaw + (h.odo.yaw_rad - prev.odo.yaw_rad)))
        if abs(resid) < self._hdg_consistency:
            self._consistent += 1
            self._heading_resid.append(resid)  # the spread of the headings that are blended, not of rejected ones
        else:
            self._consistent = 0
        if not (self._trusted and self._consistent >= fp.heading_consistent_epochs and h.fix in self._hdg_fixes):
            return
        yaw_gps_now = h.gps_yaw + (self._odo_yaw - h.odo.yaw_rad)
        ratio = heading_blend_ratio(
            self._t - self._t_heading, self._dist - self._dist_heading,
            fp.heading_time_const_s, fp.heading_dist_const_m, fp.heading_min_ratio, fp.heading_max_ratio,
        )
        self._yaw += ratio * wrap_pi(yaw_gps_now - self._yaw)
        gps_std = max(self._min_heading_std, math.sqrt(sum(r * r for r in self._heading_resid) / len(self._heading_resid)))
        self._heading_std = max(self._min_heading_std, blended_heading_std_rad(self._heading_std, gps_std, ratio))
        self._t_heading = self._t
        self._dist_heading = self._dist

    def _position_usable(self, ep: _Epoch) -> bool:
        """3.5.2's first two conditions, for either fusion: a position fix type, and a moving car (at rest the
        position is held). A refused fix is counted with its reason."""
        if ep.fix not in self._pos_fixes:
            self._reject(Reason.FIX_TYPE)
            return False
        if self._standstill:
            self._reject(Reason.STANDSTILL)
            return False
        return True

    def _blend_position(self, ep: _Epoch) -> None:
        """3.5.2: apply a trusted fix as a correction that the output converges to linearly."""
        fp = self.params.fusion
        if not self._position_usable(ep):
            return
        if not self._trusted:
            # the gate's reset counts only an unbroken run of trusted fixes (a multipath plateau ends in a ramp)
            self._gated_since = math.inf
            self._reject(Reason.NOT_TRUSTED)
            return
        if ep.std_m > self._h_std:
            self._reject(Reason.STD)
            return
        de, dn = self._odo_since(ep.odo, self._yaw)
        innov_e = ep.east_m - (self._e - de)
        innov_n = ep.north_m - (self._n - dn)
        innov = math.hypot(innov_e, innov_n)
        if self._latched:
            # the receiver's std is not believed after a detected jump: only DR's own error bound counts; and a
            # large correction waits until GNSS has stayed self-consistent for longer than a multipath plateau
            # lasts (after long DR the error bound is wide, and a plateau looks just like our own drift)
            gate = fp.latch_sigma * self._h_std + fp.gate_margin_m
            small = fp.latch_sigma * ep.std_m + fp.latch_small_m
            if innov > small and self._t - self._trusted_since < fp.latch_confirm_s:
                self._reject(Reason.LATCH)
                return
        else:
            gate = fp.gate_sigma * math.hypot(ep.std_m, self._h_std) + fp.gate_margin_m
        if innov > gate:
            if self._gated_since == math.inf:
                self._gated_since = self._t
            if self._t - self._gated_since < fp.gate_reset_s:
                self._reject(Reason.GATE)
                return
        self._gated_since = math.inf
        self._latched = False
        self._corr_e, self._corr_n = innov_e, innov_n
        self._corr_speed = correction_speed_mps(innov, fp.blend_time_s, fp.min_correction_mps, fp.max_correction_mps)
        self._h_std = ep.std_m  # 3.5.3: replaced by the receiver's std
        self._t_applied = self._t
        self._reason = ""

    def _ekf_update(self, ep: _Epoch) -> None:
        """3.5.2 with the filter: the fix weighted against DR's covariance, gated, and a way back.

        The fix's variance is its std (the receiver's, else the fix type's default), inflated by the spread
        observed for its fix class and by its error correlation (a fix counts fully only ``corr_time`` after
        the last one applied: canyon errors stay on one side for tens of seconds). The update corrects the
        pose, the offset, the scale and the latency together; the position part becomes the correction the
        output converges to linearly (no jumps), as in the paper.

        Ways back (issue 11: no state in which good GNSS is refused for ever): a fix that 3.3 trusts but the
        gate refuses for ``reanchor_s`` in a row means DR is wrong (GNSS agrees with DR's shape, not with its
        position): the position covariance opens by the innovation and the heading restarts from the GPS
        heading. Fixes refused for ``reset_s`` for any reason reset the filter's confidence in its
        calibration (offset and heading back to their priors), so the thresholds of 3.3 widen too.
        """
        kp = self.params.ekf
        if not self._position_usable(ep):
            return
        P = self._P
        t = self._t
        cls = EKF_FIX_CLASS.get(ep.fix, "other")
        tau = self._corr_time[cls]
        since = t - self._applied_t[cls]
        corr = tau / since if tau > since > 0.0 else 1.0
        r = ep.std_m * ep.std_m * self._inflation[cls] * corr
        de, dn = self._odo_since(ep.odo, self._yaw)
        innov_e = ep.east_m - (self._e + self._corr_e - de)
        innov_n = ep.north_m - (self._n + self._corr_n - dn)
        # the latency is left to the clock regression (_ekf_latency_update): in positions it trades with an offset
        he, hn = ekf.position_h(dn, -de)
        d2 = ekf.mahalanobis2(P, he, hn, r, innov_e, innov_n)
        if self._refused_since == math.inf:
            self._refused_since = t
        if self._trusted:
            # honesty (issue 11): a self-consistent fix that disagrees with the output by d means one of the two is off
            # by about d; until they agree again the reported h_std is at least DISAGREEMENT_SHARE x d (a peak that
            # decays over DISAGREEMENT_TAU_S), whichever the filter believes
            innov_m = math.hypot(innov_e, innov_n)
            decayed = self._disagree_m * math.exp(-(t - self._disagree_t) / DISAGREEMENT_TAU_S)
            self._disagree_m, self._disagree_t = max(innov_m, decayed), t
            # the spread of the fixes 3.3 trusts against what the filter expects (chi-square 2 dof: mean 2), clipped
            # so one outlier moves it little: a receiver that under-reports its std gets its fixes weighted down
            nis = d2 if d2 < 2.0 * kp.gate_chi2 else 2.0 * kp.gate_chi2
            infl = self._inflation[cls] * (1.0 + (0.5 * nis - 1.0) / kp.adapt_epochs)
            self._inflation[cls] = min(max(infl, 1.0), kp.max_inflation)
        latch = False
        fp = self.params.fusion
        if self._latched and self._trusted:
            # after a validation failure (a jump or ramp away from DR) the receiver's std is not believed: a large
            # correction waits until GNSS has stayed self-consistent longer than a multipath plateau lasts (3.5.2's
            # latch, kept for the filter: a plateau agrees with itself, not with DR)
            innov = math.hypot(innov_e, innov_n)
            small = fp.latch_sigma * math.hypot(ekf.position_std_m(P), ep.std_m) + fp.latch_small_m
            latch = innov > small and t - self._trusted_since < fp.latch_confirm_s
        if not self._trusted or latch or d2 > kp.gate_chi2:
            if t - self._refused_since >= kp.reset_s:
                self._reset_confidence()
            if not self._trusted:
                self._ekf_gated_since = math.inf
                self._reject(Reason.NOT_TRUSTED)
                return
            if latch:
                self._reject(Reason.LATCH)
                return
            if self._ekf_gated_since == math.inf:
                self._ekf_gated_since = t
            if t - self._ekf_gated_since < kp.reanchor_s:
                self._reject(Reason.GATE)
                return
            self._reanchor(innov_e, innov_n)
        self._ekf_gated_since = self._refused_since = math.inf
        self._latched = False
        dx = [0.0] * ekf.N_STATES
        ekf.scalar_update(P, he, r, innov_e, dx)
        ekf.scalar_update(P, hn, r, innov_n, dx)
        # a receiver's error is correlated over tens of seconds: averaging its fixes does not take the fused
        # position below one fix's error (DRMS = its std), whatever the white-noise algebra says
        floor = 0.5 * ep.std_m * ep.std_m * self._inflation[cls]
        ekf.floor_position(P, floor)
        self._inject(dx)
        self._applied_t[cls] = t
        corr_m = math.hypot(self._corr_e, self._corr_n)
        self._corr_speed = correction_speed_mps(corr_m, fp.blend_time_s, fp.min_correction_mps, kp.max_correction_mps)
        self._t_applied = t
        self._reason = ""

    def _ekf_heading_update(self, h: _Epoch) -> None:
        """3.5.1 with the filter: a stable GPS heading as a measurement of the heading at its epoch.

        Only fits that share no fix with the previous one are compared (overlapping fits agree with each
        other whatever the truth); the heading is consistent when it matches the previous one carried forward
        by DR within fusion.heading_consistency_deg for fusion.heading_consistent_epochs in a row. Its variance is
        the observed spread of those residuals (it sees the receiver's correlated error the way the fit does,
        unlike the std-based sqrt(2) std / span), floored at error.min_heading_std_deg. The heading at the epoch
        is the heading now minus the odometry's turn since, which the offset enters over the elapsed time.
        """
        prev = self._hdg_prev
        if prev is not None and h.t_s - prev.t_s < h.fit_span_s:
            return  # shares fixes with the previous one
        self._hdg_prev = h
        fp = self.params.fusion
        if prev is None or h.t_s - prev.t_s > 2.0 * max(h.fit_span_s, self._max_epoch_gap_s):
            self._consistent = 0
            return
        resid = wrap_pi(h.gps_yaw - (prev.gps_yaw + (h.odo.yaw_rad - prev.odo.yaw_rad)))
        if abs(resid) >= self._hdg_consistency:
            self._consistent = 0
            return
        self._consistent += 1
        self._heading_resid.append(resid)
        if not (self._trusted and self._consistent >= self.params.ekf.heading_consistent_fits and h.fix in self._hdg_fixes
                and not self._standstill):
            return
        # two fits' errors in each residual: one heading's variance is half their mean square
        spread2 = 0.5 * sum(r * r for r in self._heading_resid) / len(self._heading_resid)
        r = max(spread2, self._min_heading_std ** 2)
        P = self._P
        since = self._t - h.t_s
        hy = [0.0] * ekf.N_STATES
        hy[ekf.YAW] = 1.0
        hy[ekf.OFFSET] = since  # yaw at the epoch = yaw now - sum(raw - offset) dt since
        innov = wrap_pi(h.gps_yaw - (self._yaw - (self._odo_yaw - h.odo.yaw_rad)))
        if innov * innov > self.params.ekf.gate_chi2 * 0.5 * (ekf.variance_along(P, hy) + r):  # 1 dof: half the 2-dof gate
            return
        dx = [0.0] * ekf.N_STATES
        ekf.scalar_update(P, hy, r, innov, dx)
        self._inject(dx)

    def _inject(self, dx: list[float]) -> None:
        """Error state into the nominal state: the pose (position as a correction to converge to), the
        calibrations (offset, scale, latency), each kept within its configured limit.

        With drift.enabled = false the offset is a considered, not an estimated, state: its residual
        (error.heading_drift_dps) keeps growing the heading error, but it is never corrected or reduced."""
        if not self._drift_on:
            dx[ekf.OFFSET] = 0.0
            ekf.set_variance(self._P, ekf.OFFSET, self._heading_drift_rps ** 2)
        self._corr_e += dx[ekf.E]
        self._corr_n += dx[ekf.N]
        self._yaw += dx[ekf.YAW]
        latency_before = self._latency.value
        for ctrl, d in ((self._drift, dx[ekf.OFFSET]), (self._scale, dx[ekf.SCALE]), (self._latency, dx[ekf.LATENCY])):
            lo, hi = ctrl.center - ctrl.limit, ctrl.center + ctrl.limit
            v = ctrl.value + d
            ctrl.value = lo if v < lo else hi if v > hi else v
        if self._latency.value != latency_before:  # the clock regression reports the residual of what is in use
            self._clockmon.shift(self._latency.value - latency_before)

    def _reanchor(self, innov_e: float, innov_n: float) -> None:
        """GNSS self-consistent but far from DR for reanchor_s: the position covariance opens by the innovation,
        and the heading restarts from the newest GPS heading (its std from the fit)."""
        P = self._P
        ekf.inflate_position(P, innov_e * innov_e + innov_n * innov_n)
        h = self._last_heading_epoch
        if h is not None and h.usable_heading and self._t - h.t_s <= self.params.ekf.reanchor_s:
            yaw_now = h.gps_yaw + (self._odo_yaw - h.odo.yaw_rad)
            self._yaw += wrap_pi(yaw_now - self._yaw)
            off_std = math.sqrt(P[ekf.OFFSET][ekf.OFFSET])
            ekf.set_variance(P, ekf.YAW, h.gps_yaw_std ** 2 + (off_std * (self._t - h.t_s)) ** 2)
        self.rejections["way back: GNSS self-consistent but far from DR, re-anchored"] += 1

    def _reset_confidence(self) -> None:
        """Fixes refused for ekf.reset_s: the filter trusts its calibration less (heading and offset back to their
        cold priors), so 3.3's thresholds widen and the position covariance grows with the distance driven until
        the gate lets GNSS in (longer than any multipath episode; the position itself is not opened)."""
        P = self._P
        kp = self.params.ekf
        if self._drift_on:
            ekf.set_variance(P, ekf.OFFSET, max(P[ekf.OFFSET][ekf.OFFSET], math.radians(kp.initial_offset_std_dps) ** 2))
        ekf.set_variance(P, ekf.YAW, max(P[ekf.YAW][ekf.YAW], math.radians(self.params.error.initial_heading_std_deg) ** 2))
        self._refused_since = self._t
        self.rejections["way back: fixes refused too long, filter confidence reset"] += 1

    # ------------------------------------------------------------------ outputs
    def calibration(self) -> Calibration:
        """The learned sensor errors now."""
        return Calibration(self._drift.value, self._mount.value, self._scale.value, self._latency.value, learned=True)

    def calibration_notes(self) -> list[str]:
        """Why a calibration was not learned, in words for the run summary (empty when all were)."""
        p, notes = self.params, []
        if p.mount.enabled and self._mount.updates == 0:
            if not self.imu_seen:
                why = "no IMU samples"
            elif not self._mount_fix_seen:
                why = f"it needs heights from fix types {', '.join(map(str, p.mount.fixes))} (mount.fixes) and this drive had none"
            else:
                why = f"less than mount.window_m = {p.mount.window_m:g} m of trusted RTK heights"
            notes.append(f"mount pitch not learned ({why}): the slope uses the calibration it started with")
        return notes

    def calibration_settled(self) -> bool:
        if self._settled:  # flips only accumulate: once settled, always settled
            return True
        p = self.params
        P = self._P
        if P is not None:  # the filter: settled once offset and scale are known to their calibrated-file std
            self._settled = (math.sqrt(P[ekf.OFFSET][ekf.OFFSET]) <= math.radians(p.ekf.calibrated_offset_std_dps)
                             and math.sqrt(P[ekf.SCALE][ekf.SCALE]) <= p.ekf.calibrated_scale_std_frac)
            return self._settled
        self._settled = (not p.drift.enabled or self._drift.settled(p.drift.settled_flips)) and (
            not p.scale.enabled or self._scale.settled(p.scale.settled_flips)
        )
        return self._settled

    def _faults_now(self, t: float) -> str:
        """The fault flags, recomputed when an event was raised, the GNSS verdict changed, or every
        FLAG_REFRESH_S (the time-out conditions): building them at every 100 Hz step cost a sixth of the step."""
        n_raised, reason = self._events.n_raised, self._reason
        if n_raised != self._faults_n or reason is not self._faults_reason or not t - self._faults_t < FLAG_REFRESH_S:
            self._faults, self._faults_n, self._faults_reason, self._faults_t = self._fault_flags(t), n_raised, reason, t
        return self._faults

    def state(self) -> StepOutput:
        """The output and diagnostics after the last step (see :class:`StepOutput`)."""
        t = self._t if self._t is not None else NAN
        corr = math.hypot(self._corr_e, self._corr_n)
        if not self._init:
            mode, status = Mode.INIT, Status.INITIALISING
            e = n = yaw = h_std = NAN
            pre = self._pre_fix
            moved = self._dist - pre.odo.dist_m if pre is not None else math.inf
            course = self._pre_course
            # carried forward along the course of the last two fixes (no heading yet); with no course yet,
            # shown only while the car has hardly moved (a held position would jump when the next fix comes)
            if (math.isfinite(course) or moved <= PRE_INIT_MAX_HELD_M) and t - pre.t_s <= self._gnss_timeout_s:
                e, n = pre.east_m, pre.north_m
                if moved > 0.0 and math.isfinite(course):
                    e += moved * math.cos(course)
                    n += moved * math.sin(course)
                h_std = pre.std_m + moved
        else:
            e, n, yaw = self._e, self._n, (self._yaw + math.pi) % TWO_PI - math.pi  # wrap_pi, inlined: every step
            P = self._P
            if P is not None:
                self._h_std = math.sqrt(P[0][0] + P[1][1])
                if self._disagree_m > 0.0:
                    own = DISAGREEMENT_SHARE * self._disagree_m * math.exp(-(t - self._disagree_t) / DISAGREEMENT_TAU_S)
                    if own > self._h_std:
                        self._h_std = own
                self._heading_std = math.sqrt(P[2][2])
            h_std = math.hypot(self._h_std, corr)
            if t - self._t_applied > self._gnss_timeout_s:
                mode, status = Mode.DR, Status.DR_ONLY
            else:
                # hysteresis: a blend starts above BLEND_START_FACTOR x converged_m and ends below converged_m (the
                # filter's small correction at every fix made the mode flip several times a second)
                if self._blending:
                    self._blending = corr > self._converged_m
                else:
                    self._blending = corr > BLEND_START_FACTOR * self._converged_m
                mode = Mode.BLEND if self._blending else Mode.GNSS
                status = Status.FUSED if self.calibration_settled() else Status.CALIBRATING
        return StepOutput(
            t, e, n, yaw, self._speed, h_std, mode, status,
            self._slope, self._drift.value, self._mount.value, self._scale.value,
            self._val_error, self._trusted, self._reason, self._heading_std, corr,
            self._standstill, self._reverse, self._faults_now(t),
        )


def _finite_number(x) -> bool:
    """A usable number (fix codes arrive as ints, or floats from a reader that saw a blank)."""
    try:
        return math.isfinite(x)
    except TypeError:
        return False

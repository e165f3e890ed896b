"""The engine's input monitor: every sample is admitted, checked and cleaned here before it reaches DR.

Admission (each stream's time guard), the physical checks (yaw-rate spikes and
stuck values, single-wheel glitches, wheel dropouts, IMU saturation, frozen
GNSS), the bridging of a silent speed sensor, the rate-following limits and
the fault flags (docs/faults.md) all live here; the checks themselves are
:mod:`rtkdr.core.monitor`'s, the GNSS chords (the bridged speed's reference,
the clock-offset pairs) :mod:`rtkdr.core.gnss_chords`'s. Each ``*_sample``
method takes one sample and returns what the estimator should use (or None:
dropped), counting what it drops or replaces in the shared ``rejections``.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from typing import Final

from rtkdr.core.config import Params
from rtkdr.core.dr import YawRateIntegral
from rtkdr.core.fmath import isfinite
from rtkdr.core.gnss_chords import GnssChords
from rtkdr.core.monitor import (
    FLAG_SEPARATOR,
    ClockOffsetMonitor,
    DropoutMonitor,
    EventFlags,
    Flag,
    PERIOD_WARMUP,
    Limits,
    StreamClock,
    YawMonitor,
    repair_wheels,
    wheel_outliers,
)
from rtkdr.core.types import GNSS_BENIGN_REASONS, GnssPosition, Imu, Stream, WheelSpeeds, WheelTicks, YawRate

NAN: Final = math.nan
INF: Final = math.inf
PERIODS_FOR_TIMEOUT: Final = 2.5  # a stream is stale after this many of its own periods (or its configured time-out, if longer)
PERIODS_FOR_JUMP: Final = 4.0  # a fixed-rate stream silent this many periods (or monitor.time_jump_s) has a gap
LIMITS_REFRESH_GAPS: Final = 16  # a stream's period-derived limits are refreshed every this many samples
FLAG_REFRESH_S: Final = 0.05  # time-out fault flags are re-evaluated at least this often [s]
SLOPE_FROZEN: Final = -INF  # imu_sample's acceleration when the slope must not use the sample (saturation)
TICK_SPEED_WINDOW_S: Final = 0.2  # wheel-tick speed (not distance) over this long: a tick is centimetres
REGULAR_STREAMS: Final = frozenset((Stream.WHEELS, Stream.YAW_RATE, Stream.IMU))  # fixed-rate sensors: a gap is a time jump
DROP_REASON: dict[str, str] = {  # the rejection text of a sample dropped by its stream's time guard
    Flag.NAN_INPUT: "nan/inf or implausible time stamp",
    Flag.DUPLICATE: "time not increasing",  # the same stamp again: the reason the engine always gave
    Flag.OUT_OF_ORDER: "out of order (older than the last sample)",
    Flag.TIME_JUMP: "time jumped (back: dropped until time passes again; far ahead: until a second stamp confirms)",
}
# the streams as module constants: compiled, reading an enum member from its class costs ~900 instructions
_WHEELS: Final = Stream.WHEELS
_YAW_RATE: Final = Stream.YAW_RATE
_IMU: Final = Stream.IMU
_GNSS: Final = Stream.GNSS


class RateLimits:
    """The time-outs that follow each stream's measured rate (issue 11), shared with the engine's parts [s]."""

    __slots__ = ("max_gap_s", "wheel_timeout_s", "yaw_timeout_s", "gnss_timeout_s", "max_epoch_gap_s")

    def __init__(self, p: Params):
        self.max_gap_s = p.vehicle.max_gap_s  # a speed-sensor gap longer than this is counted as bridged
        self.wheel_timeout_s = p.monitor.wheel_timeout_s  # speed sensor silent this long: bridged steps
        self.yaw_timeout_s = p.dr.yaw_rate_timeout_s  # yaw rate older than this is stale
        self.gnss_timeout_s = p.gnss.timeout_s  # no fix applied for this long: dr-only
        self.max_epoch_gap_s = p.gnss.max_epoch_gap_s  # fixes further apart form no heading fit


class InputMonitor:
    """Admission and cleaning of every input; its state is the inputs' (latest yaw rate, GNSS chord speeds, ...)."""

    def __init__(self, params: Params, rejections: Counter):
        self.params = p = params
        self.rejections = rejections
        self.limits = RateLimits(p)
        self.lim = Limits.of(p.monitor)
        self.t_engine: float | None = None  # the engine's time (its last step), for event flags
        # the time guard's limits [s], as attributes: compiled, a call with *args goes through Python
        self._max_abs_time_s, self._time_jump_s, self._time_outlier_s = p.monitor.max_abs_time_s, p.monitor.time_jump_s, p.monitor.time_outlier_s
        self._gap_limit = {name: p.monitor.time_jump_s for name in Stream}  # a fixed-rate stream's gap [s]
        self._bridge_period_s = 1.0 / p.monitor.bridge_rate_hz
        self._lat = (p.dr.wheel_latency_s, p.dr.yaw_rate_latency_s, p.dr.imu_latency_s)  # stamps minus these
        self._pos_fixes = frozenset(p.gnss.position_fixes)
        self._track_m = p.vehicle.track_width_m
        self.clocks = {name: StreamClock() for name in Stream}
        self.yawmon = YawMonitor()
        self.dropout = DropoutMonitor()
        self.clockmon = ClockOffsetMonitor()
        self.chords = GnssChords(self.lim, self.clockmon, self._pos_fixes)  # chord speeds, clock-offset pairs
        self.events = EventFlags()
        # --- the cleaned inputs ---
        self.yaw_raw_rps = NAN  # the latest yaw rate to use (raw: the offset included)
        self.yaw_t_s = -math.inf
        self.yaw_area = YawRateIntegral()  # of yaw_raw_rps: the DR steps' heading changes (3.2)
        self.imu_last_t = -math.inf  # last IMU sample the slope used
        self._ticks: tuple[float, float, float, float] | None = None
        self._tick_window: deque[tuple[float, float]] = deque()  # (t, cumulative signed tick distance) for the speed
        self._tick_dist = 0.0
        self._axle_diff = (0.0, 0.0)  # last good right-minus-left wheel speed, front and rear axle [m/s]
        self._wheel_t = -math.inf  # time of the last real (not bridged) speed-sensor step
        self._yaw_sensor_t = -math.inf  # time of the last yaw rate from the sensor itself
        self._yaw_subst_t = -math.inf  # time the yaw rate was last taken from the wheels/gyro
        self._imu_sat_until = -math.inf  # slope update frozen until then (saturation)
        self._imu_acc = NAN  # longitudinal acceleration the IMU saw last (inf at a rail) [m/s^2]
        self._imu_acc_t = -math.inf
        self._gnss_t = -math.inf  # last accepted fix (time of validity)
        self._bridged_since = math.inf  # first step of the current bridged stretch (dropout or silence)
        self._wheel_clock_suspect_s = 0.0  # the speed stream jumped forwards this much and has not jumped back
        self._faults, self._faults_n, self._faults_t = "", -1, -math.inf
        self._faults_reason: str | None = None  # faults() cache

    # ------------------------------------------------------------------ admission
    def now(self) -> float:
        """The engine's time for event flags (inf before the first step: pinned when first shown)."""
        return self.t_engine if self.t_engine is not None else math.inf

    def drop(self, reason: str, flag: str) -> None:
        """Count a dropped or replaced sample and raise its flag."""
        self.rejections[reason] += 1
        self.events.raise_(flag, self.now())

    def admit(self, stream: Stream, t_s: float) -> bool:
        """The stream's time guard: nan, duplicate, out-of-order and backwards-jumped samples are dropped and counted."""
        clock = self.clocks[stream]
        flag = clock.check(t_s, self._max_abs_time_s, self._time_jump_s, self._time_outlier_s)
        if flag is None:
            n = clock.n_gaps
            if n % LIMITS_REFRESH_GAPS == 0 or 0 < n <= PERIOD_WARMUP:
                # at every gap while the rate is first measured: a 5 Hz stream is not "silent" for its first 3 s
                # because the configured time-outs (0.2 s) are a guess until then
                self._refresh_limits(stream, clock.period_s)
            if clock.gap_s <= self._gap_limit[stream]:
                return True  # the common case: on time, no gap
        if flag is not None:
            if stream == _GNSS and t_s < clock.last_t:
                # an older fix goes on to the epoch logic, which counts it (fix older than the pose history / time not
                # increasing): flagged here, counted once there
                self.events.raise_(flag, self.now())
                return True
            self.drop(f"{stream}: {DROP_REASON[flag]}", flag)
            if flag == Flag.TIME_JUMP and stream == _WHEELS:
                self._wheel_clock_suspect_s = 0.0  # the clock came back: the samples are on time again
            return False
        if stream in REGULAR_STREAMS and clock.gap_s > self._gap_limit[stream] and clock.gap_s != math.inf:
            # a fixed-rate sensor silent this long: its clock jumped forwards (or it restarted); the gap is bridged
            self.drop(f"{stream}: gap (time jumped forwards or the stream restarted)", Flag.TIME_JUMP)
            if stream == _WHEELS:
                # its samples may now describe the car up to the gap earlier: their speed is suspect until it jumps back
                self._wheel_clock_suspect_s = clock.gap_s
        return True

    def _refresh_limits(self, stream: Stream, period_s: float) -> None:
        """Stale, gap and bridging limits follow each stream's own measured rate (issue 11: CAN at 5-100 Hz,
        GNSS at 0.5-20 Hz): the configured time-outs are floors, PERIODS_FOR_TIMEOUT periods the limit."""
        p, lims = self.params, self.limits
        k = PERIODS_FOR_TIMEOUT * period_s
        self._gap_limit[stream] = max(p.monitor.time_jump_s, PERIODS_FOR_JUMP * period_s)
        if stream == _WHEELS:
            lims.wheel_timeout_s = max(p.monitor.wheel_timeout_s, k)
            lims.max_gap_s = max(p.vehicle.max_gap_s, k)
        elif stream == _YAW_RATE:
            lims.yaw_timeout_s = max(p.dr.yaw_rate_timeout_s, k)
        elif stream == _GNSS:
            lims.gnss_timeout_s = max(p.gnss.timeout_s, k)
            lims.max_epoch_gap_s = max(p.gnss.max_epoch_gap_s, k)

    # ------------------------------------------------------------------ yaw rate and IMU
    def _yaw_ok(self, t: float) -> bool:
        """The yaw-rate sensor is fresh, changing and not replaced: good enough to learn the alternative rates from."""
        ym, yaw_timeout = self.yawmon, self.limits.yaw_timeout_s
        return (t - self._yaw_sensor_t <= yaw_timeout and t - self._yaw_subst_t > yaw_timeout and not ym.stuck
                and t - ym.same_since <= 0.5 * self.lim.yaw_stuck_s)

    def yaw_rate_sample(self, s: YawRate, offset_rps: float) -> float | None:
        """The yaw rate after the spike and stuck checks becomes ``yaw_raw_rps``; returns its time (None: not admitted)."""
        t_s, r = s  # the fields in order: compiled, reading a NamedTuple's field by name is a Python attribute lookup
        if not self.admit(_YAW_RATE, t_s):
            return None
        t = t_s - self._lat[1]
        if not isfinite(r):
            self.drop("yaw_rate: nan/inf", Flag.NAN_INPUT)
            return t
        ym, lim = self.yawmon, self.lim
        stuck = ym.update_stuck(t, r, r - offset_rps, lim)
        if ym.is_spike(t, r, lim):
            self.drop("yaw_rate: spike replaced by the last good value", Flag.YAW_SPIKE)
            if not isfinite(ym.good):
                return t  # nothing good yet to replace it with
            r = ym.good
        else:
            ym.accept(t, r)
        self._yaw_sensor_t = t
        alt = ym.alternative(t, lim) if stuck else NAN
        if isfinite(alt):
            # frozen raw values while the wheels/gyro turn: take the yaw rate from them (offset-free + the offset DR removes)
            self.drop("yaw_rate: stuck, taken from the wheels/gyro", Flag.YAW_STUCK)
            r = alt + offset_rps
            self._yaw_subst_t = t
        elif stuck:
            self.drop("yaw_rate: stuck, no wheels/gyro to replace it", Flag.YAW_STUCK)
        self.set_yaw(t, r)
        return t

    def set_yaw(self, t: float, r: float) -> None:
        """The yaw rate to use from ``t`` [s] on: ``r`` [rad/s], raw (the offset included); it joins the integral."""
        self.yaw_raw_rps = r
        self.yaw_t_s = t
        self.yaw_area.add(t, r, self.limits.yaw_timeout_s)

    def imu_sample(self, s: Imu, tilt_rad: float, offset_rps: float) -> tuple[float, float] | None:
        """IMU checks. Returns None (not admitted) or (its time, the acceleration along the road the
        accelerometers see [m/s^2]: nan without them, ``SLOPE_FROZEN`` when the slope must not use the sample).

        tilt_rad: the road slope plus the mount pitch now (the accelerometers' own tilt).
        """
        t_s, ax, ay, az, gx, gy, gz = s  # the fields in order (see yaw_rate_sample)
        if not self.admit(_IMU, t_s):
            return None
        t = t_s - self._lat[2]
        lim = self.lim  # Limits: its copies of the config fields read here (monitor.MIRRORED)
        ax_ok, az_ok, gy_ok = isfinite(ax), isfinite(az), isfinite(gy)
        acc_ok = ax_ok and az_ok
        acc_seen = NAN
        rail, gyro_rail = lim.imu_acc_rail_mps2, lim.imu_gyro_rail_rps
        if acc_ok:
            # the acceleration the accelerometers see along the road (their slope removed): the slope filter's
            # weight and the dropout check's witness (a rail reads as a violent acceleration)
            acc_seen = ax * math.cos(tilt_rad) - az * math.sin(tilt_rad)
            self._imu_acc = math.inf if (abs(ax) >= rail or abs(az) >= rail) else acc_seen
            self._imu_acc_t = t
        # a finite axis at a rail (non-finite axes are counted below, not taken as a rail)
        if (rail <= abs(ax) < INF or rail <= abs(ay) < INF or rail <= abs(az) < INF
                or gyro_rail <= abs(gx) < INF or gyro_rail <= abs(gy) < INF or gyro_rail <= abs(gz) < INF):
            # clipped at a rail: the samples around it are clipped vibration too, so the slope is frozen for a while
            self._imu_sat_until = t + lim.imu_saturation_hold_s
            self.drop("imu: saturated (slope update frozen)", Flag.IMU_SATURATED)
            return t, SLOPE_FROZEN
        if t < self._imu_sat_until:
            self.drop("imu: after a saturation (slope update frozen)", Flag.IMU_SATURATED)
            return t, SLOPE_FROZEN
        if isfinite(gz):
            dt = t - self.yawmon.gyro_t
            self.yawmon.gyro_rate(t, gz, dt if 0 < dt <= lim.imu_timeout_s else 0.0,
                                  self.yaw_raw_rps - offset_rps, self._yaw_ok(t), self.lim)
        if not (acc_ok and gy_ok) and (ax_ok or az_ok or gy_ok):
            # the slope filter falls back on what is left (gyro only, or accelerometers only): counted, not silent
            self.drop("imu: nan/inf in acc_x/acc_z/gyro_y (the rest used)", Flag.NAN_INPUT)
        return t, acc_seen

    # ------------------------------------------------------------------ GNSS
    def gnss_sample(self, g: GnssPosition, speed_mps: float, latency_s: float) -> GnssPosition | None:
        """A fix after the time guard and the plausibility checks (None: dropped; ``BAD_FIX``: nan/inf or off the
        plane, for the engine to count as :attr:`Reason.NAN`); an unusable height or std becomes nan. Fixes on
        time also join the clock-offset queue."""
        if not self.admit(_GNSS, g.t_s):
            return None
        cfg = self.lim.cfg
        lim_m = cfg.max_plane_coord_m
        if not (isfinite(g.east_m) and isfinite(g.north_m) and abs(g.east_m) <= lim_m and abs(g.north_m) <= lim_m
                and _finite_number(g.fix)):
            self.events.raise_(Flag.NAN_INPUT, self.now())
            return BAD_FIX
        std_ok = 0.0 <= g.h_std_m <= lim_m  # False for nan too; a std beyond any plane's range is no std either
        if not (isfinite(g.up_m) and std_ok):
            # an unusable height or std is unknown, not an error in the position (the fix type's default std is used:
            # an absurd std squared overflowed the filter's variances)
            if not std_ok and isfinite(g.h_std_m):
                self.rejections["gnss: implausible std (the fix type's default used)"] += 1
            g = g._replace(up_m=g.up_m if isfinite(g.up_m) else NAN, h_std_m=g.h_std_m if std_ok else NAN)
        if g.t_s < self.clocks[_GNSS].last_t:  # an older fix: only the epoch logic sees it (and counts it)
            return g
        if (g.east_m, g.north_m) == self.chords.last_position() and abs(speed_mps) > cfg.gnss_frozen_speed_mps:
            # a receiver never repeats a position to the last digit while the car moves: a frozen solution
            self.drop("gnss: frozen position while moving", Flag.GNSS_FROZEN)
            return None
        t_fix = g.t_s - latency_s
        self._gnss_t = t_fix
        self.chords.add(g, t_fix, self.limits.max_epoch_gap_s)
        return g

    # ------------------------------------------------------------------ speed sensor
    def wheel_speeds_sample(self, s: WheelSpeeds, offset_rps: float) -> tuple[float, float] | None:
        """Four wheels: a single-wheel glitch is rebuilt from its axle partner; feeds the wheel-difference yaw rate.
        Returns (time, vehicle speed [m/s]) or None (dropped)."""
        if not self.admit(_WHEELS, s.t_s):
            return None
        t = s.t_s - self._lat[0]
        lim = self.lim
        wheels = (s.fl_mps, s.fr_mps, s.rl_mps, s.rr_mps)
        yaw_now = self.yaw_raw_rps - offset_rps
        bad = wheel_outliers(wheels, yaw_now, self._track_m, lim)
        if bad:
            fixed = repair_wheels(wheels, bad, self._axle_diff) if len(bad) < len(wheels) else None
            if fixed is None:
                self.drop("wheels: nan/inf wheel speeds", Flag.NAN_INPUT)
                return None
            nonfinite = any(not isfinite(wheels[i]) for i in bad)
            self.drop("wheels: one wheel rebuilt from its axle partner", Flag.NAN_INPUT if nonfinite else Flag.WHEEL_GLITCH)
            wheels = fixed
        else:
            self._axle_diff = (wheels[1] - wheels[0], wheels[3] - wheels[2])
        fl, fr, rl, rr = wheels
        dt = t - self.yawmon.alt_t
        self.yawmon.wheel_rate(t, rl, rr, s.reverse, self._track_m, dt if 0 < dt <= lim.wheel_timeout_s else 0.0,
                               yaw_now, self._yaw_ok(t) and not bad, lim)
        src = self.params.vehicle.speed_source
        if src == "rear":
            return t, 0.5 * (rl + rr)
        if src == "front":
            return t, 0.5 * (fl + fr)
        return t, 0.25 * (fl + fr + rl + rr)

    def wheel_ticks_sample(self, s: WheelTicks) -> tuple[float, float, bool, float] | None:
        """Cumulative pulse counters -> (time, speed [m/s], reverse, distance [m]) (3.1: pulses x metres per pulse)."""
        if not self.admit(_WHEELS, s.t_s):
            return None
        vp = self.params.vehicle
        ticks = (s.fl_ticks, s.fr_ticks, s.rl_ticks, s.rr_ticks)
        if not all(isfinite(x) for x in ticks):
            self.drop("wheels: nan/inf tick counters", Flag.NAN_INPUT)
            return None
        if vp.ticks_per_rev <= 0 or vp.wheel_circumference_m <= 0:
            raise ValueError("wheel ticks need vehicle.ticks_per_rev and vehicle.wheel_circumference_m")
        prev, self._ticks = self._ticks, ticks
        t = s.t_s - self._lat[0]
        if prev is None or self.t_engine is None:
            return t, 0.0, s.reverse, 0.0
        deltas = [b - a for a, b in zip(prev, ticks)]
        if vp.ticks_wrap > 0:  # counters wrap: take the shortest way round
            half = 0.5 * vp.ticks_wrap
            deltas = [(d + half) % vp.ticks_wrap - half for d in deltas]
        chosen = {"rear": deltas[2:], "front": deltas[:2]}.get(vp.speed_source, deltas)
        dist = abs(sum(chosen) / len(chosen)) * vp.wheel_circumference_m / vp.ticks_per_rev
        reverse = s.reverse or sum(chosen) < 0
        dt = t - self.t_engine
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
        if abs(dist / dt if dt > 0 else 0.0) > self.lim.max_speed_mps:
            self.drop("wheels: implausible tick speed", Flag.WHEEL_GLITCH)
            window.pop()
            self._tick_dist -= dist
            return None
        return t, speed, reverse, dist

    def wheel_speed_check(self, t: float, v: float, reverse: bool) -> tuple[float, bool, bool] | None:
        """A speed after the plausibility and dropout checks: (speed to use, reverse, bridged) or None (dropped)."""
        lim = self.lim  # Limits: its copies of the config fields read here (monitor.MIRRORED)
        if abs(v) > lim.max_speed_mps:
            self.drop("wheels: implausible speed", Flag.WHEEL_GLITCH)
            return None
        imu_fresh = t - self._imu_acc_t <= lim.imu_timeout_s
        # the IMU, where there is one, must not see the braking the wheels claim (a real hard stop it does see)
        imu_calm = not imu_fresh or abs(self._imu_acc) < 0.5 * lim.max_decel_mps2
        v_ref = self.chords.step_speed(t, self.limits.gnss_timeout_s)
        v_use, bridged = self.dropout.check(t, v, v_ref, imu_calm, self.lim)
        if bridged:
            self.drop("wheels: dropout bridged at the last speed", Flag.WHEEL_DROPOUT)
        reverse = reverse or v_use < 0.0
        return (-abs(v_use) if reverse else v_use), reverse, bridged

    def bridge_speed(self, t: float, speed_mps: float, reverse: bool) -> float | None:
        """The speed sensor is silent: the speed to step on at this yaw/IMU sample (the GNSS chord speed, else the
        last speed), or None while it is not silent."""
        t_engine = self.t_engine
        if (t_engine is None or t - self._wheel_t <= self.limits.wheel_timeout_s or t - t_engine < self._bridge_period_s
                or self.clocks[_WHEELS].n_gaps == 0):  # no period measured yet: the time-out is only a guess
            return None
        v_gnss = self.chords.speed(t, self.limits.gnss_timeout_s)
        v = math.copysign(v_gnss, -1.0 if reverse else 1.0) if isfinite(v_gnss) else speed_mps
        self.drop("wheels: silent, bridged step", Flag.WHEELS_STALE)
        return v

    def before_step(self, t: float, bridged: bool, silent: bool, offset_rps: float) -> None:
        """A step is about to be taken at ``t``: the bridging bookkeeping and a substitute for a stale yaw rate."""
        if not silent:
            self._wheel_t = t
        if not bridged:
            self._bridged_since = math.inf
        elif self._bridged_since == math.inf:
            self._bridged_since = t
        if self.t_engine is not None and t - self.yaw_t_s > self.limits.yaw_timeout_s:
            alt = self.yawmon.alternative(t, self.lim)
            if isfinite(alt):  # no yaw-rate sensor: the wheel difference / gyro keeps the heading going
                self.set_yaw(t, alt + offset_rps)
                self._yaw_subst_t = t
                self.rejections["yaw_rate: stale, taken from the wheels/gyro"] += 1

    def extra_growth(self, t: float, dt: float, bridged: bool) -> tuple[float, float]:
        """3.5.3 on top of the fusion's own growth over a step of ``dt``: what the substitutes do not know.
        Returns (heading std growth [rad], position std growth [m])."""
        lim = self.lim  # Limits: its copies of the config fields read here (monitor.MIRRORED)
        d_heading = d_pos = 0.0
        if t - self._yaw_subst_t <= self.limits.yaw_timeout_s:
            d_heading = self.lim.substitute_heading_rps * dt
        if bridged:
            d_pos += lim.bridge_accel_mps2 * (t - self._bridged_since) * dt
        if self._wheel_clock_suspect_s > 0.0:  # speeds possibly late by the jump: off by up to accel x jump
            d_pos += lim.bridge_accel_mps2 * self._wheel_clock_suspect_s * dt
        return d_heading, d_pos

    # ------------------------------------------------------------------ fault flags
    def faults(self, t: float, initialised: bool, reason: str, imu_seen: bool) -> str:
        """StepOutput.faults, recomputed when an event was raised, the GNSS verdict changed, or every
        FLAG_REFRESH_S (the time-out conditions): building them at every 100 Hz step cost a sixth of the step."""
        n_raised = self.events.n_raised
        if n_raised != self._faults_n or reason is not self._faults_reason or not t - self._faults_t < FLAG_REFRESH_S:
            flags = self._fault_flags(t, initialised and reason not in GNSS_BENIGN_REASONS, imu_seen)
            self._faults, self._faults_n, self._faults_reason, self._faults_t = flags, n_raised, reason, t
        return self._faults

    def _fault_flags(self, t: float, gnss_rejected: bool, imu_seen: bool) -> str:
        """The event flags still held plus the conditions that last."""
        lim, lims = self.lim, self.limits  # lim: its copies of the config fields (monitor.MIRRORED)
        flags = set(self.events.active(t, lim.flag_hold_s))
        if self.t_engine is not None:
            if t - self._gnss_t > lims.gnss_timeout_s:
                flags.add(Flag.GNSS_STALE)
            if t - self._yaw_sensor_t > lims.yaw_timeout_s:
                flags.add(Flag.YAW_STALE)
            if self.yawmon.stuck:
                flags.add(Flag.YAW_STUCK)
            if imu_seen and t - self.imu_last_t > lim.imu_timeout_s:
                flags.add(Flag.IMU_SATURATED if t < self._imu_sat_until + lim.imu_timeout_s else Flag.IMU_STALE)
            if t - self._wheel_t > lim.wheel_timeout_s:
                flags.add(Flag.WHEEL_DROPOUT if self.dropout.held else Flag.WHEELS_STALE)
        if gnss_rejected:
            flags.add(Flag.GNSS_REJECTED)  # GNSS disagrees with DR (validation, gate, latch: whatever fusion calls it)
        if abs(self.clockmon.offset_s) > lim.max_clock_offset_s:
            flags.add(Flag.CLOCK_OFFSET)
        return FLAG_SEPARATOR.join(sorted(flags))


BAD_FIX: Final = GnssPosition(NAN, NAN, NAN)  # gnss_sample's answer for a fix with nan/inf or off the plane


def _finite_number(x) -> bool:
    """A usable number (fix codes arrive as ints, or floats from a reader that saw a blank)."""
    try:
        return isfinite(x)
    except TypeError:
        return False

"""Sensor fault detection for the engine's inputs (docs/faults.md).

Plain classes on explicit state, standard library only, no I/O: the input
monitor (:class:`rtkdr.core.inputs.InputMonitor`) holds one of each and calls
them before a sample reaches the estimator. Every check answers one question
about one sample (is its time plausible, is this yaw rate a spike, is this
wheel an outlier, ...) and the input monitor counts what is dropped or replaced. All values
are SI; the thresholds come from :class:`rtkdr.core.config.MonitorConfig`
(converted to SI once, in :class:`Limits`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Final

from rtkdr.core.config import MonitorConfig
from rtkdr.core.fmath import isfinite

NAN: Final = math.nan
FLAG_SEPARATOR: Final = ";"  # StepOutput.faults joins flags with this (the track CSV itself is comma-separated)


class Flag(StrEnum):
    """The fault flags of ``StepOutput.faults`` (docs/faults.md has the table)."""

    NAN_INPUT = "nan-input"  # a sample with nan/inf (or an implausible value) was dropped
    DUPLICATE = "duplicate"  # a sample with its stream's last time stamp was dropped
    OUT_OF_ORDER = "out-of-order"  # a sample older than its stream's last one was dropped
    TIME_JUMP = "time-jump"  # a stream's clock jumped: forwards (gap bridged) or backwards (samples dropped)
    YAW_SPIKE = "yaw-spike"  # a physically impossible yaw rate replaced by the last good one
    YAW_STUCK = "yaw-stuck"  # frozen yaw-rate values while the wheels/gyro turn: substituted
    YAW_STALE = "yaw-stale"  # no yaw rate: substituted from the wheels/gyro, or the heading held
    WHEEL_DROPOUT = "wheel-dropout"  # speed fell faster than grip allows: bridged at the last speed
    WHEEL_GLITCH = "wheel-glitch"  # one of four wheels disagrees with the others: rebuilt from its partner
    WHEELS_STALE = "wheels-stale"  # no speed sensor: the engine steps at a bridged speed
    IMU_SATURATED = "imu-saturated"  # IMU at its rail: slope update frozen
    IMU_STALE = "imu-stale"  # no IMU: slope held
    GNSS_STALE = "gnss-stale"  # no GNSS fix for longer than gnss.timeout_s
    GNSS_FROZEN = "gnss-frozen"  # the same position repeated while moving: fixes dropped
    GNSS_REJECTED = "gnss-rejected"  # GNSS disagrees with dead reckoning (validation or gate): not applied
    CLOCK_OFFSET = "clock-offset"  # GNSS time stamps offset from the CAN clock (speed-vs-acceleration regression)


MIRRORED: Final = (  # Limits' copies of MonitorConfig fields, see below
    "imu_acc_rail_mps2", "imu_saturation_hold_s", "imu_timeout_s", "max_speed_mps", "max_decel_mps2",
    "bridge_accel_mps2", "flag_hold_s", "wheel_timeout_s", "max_clock_offset_s", "dropout_release_mps",
    "max_bridge_s", "yaw_stuck_s", "alt_learn_min_s", "alt_min_speed_mps", "alt_learn_tau_s", "alt_yaw_tau_s",
)


@dataclass(frozen=True)
class Limits:
    """MonitorConfig in SI (rad, rad/s)."""

    cfg: MonitorConfig
    max_yaw_rate_rps: float
    max_yaw_accel_rps2: float
    yaw_step_allowance_rps: float
    yaw_stuck_min_rps: float
    substitute_heading_rps: float
    imu_gyro_rail_rps: float
    # copies of the MonitorConfig fields the per-sample checks read, same names and units: compiled, these are
    # C fields, a field of the (pure) config dataclass a Python attribute lookup
    imu_acc_rail_mps2: float
    imu_saturation_hold_s: float
    imu_timeout_s: float
    max_speed_mps: float
    max_decel_mps2: float
    bridge_accel_mps2: float
    flag_hold_s: float
    wheel_timeout_s: float
    max_clock_offset_s: float
    dropout_release_mps: float
    max_bridge_s: float
    yaw_stuck_s: float
    alt_learn_min_s: float
    alt_min_speed_mps: float
    alt_learn_tau_s: float
    alt_yaw_tau_s: float

    @classmethod
    def of(cls, cfg: MonitorConfig) -> "Limits":
        deg = math.radians
        return cls(cfg, deg(cfg.max_yaw_rate_dps), deg(cfg.max_yaw_accel_dps2), deg(cfg.yaw_step_allowance_dps),
                   deg(cfg.yaw_stuck_min_dps), deg(cfg.substitute_heading_dps), deg(cfg.imu_gyro_rail_dps),
                   *(float(getattr(cfg, name)) for name in MIRRORED))


PERIOD_WARMUP: Final = 5  # gaps averaged plainly before the clipped average takes over
PERIOD_GAIN: Final = 0.05  # weight of a new gap in a stream's period estimate


class StreamClock:
    """One stream's time guard: drops nan, duplicate, out-of-order and backwards-jumped samples."""

    __slots__ = ("last_t", "jumped_back", "gap_s", "ahead_t", "period_s", "n_gaps")

    def __init__(self) -> None:
        self.last_t = -math.inf
        self.jumped_back = False  # a backwards jump is being waited out
        self.gap_s = 0.0  # time since the stream's previous accepted sample (after an accept)
        self.ahead_t = NAN  # a stamp far ahead, held back until a second one confirms the jump
        self.period_s = 0.0  # the stream's measured sample period (0 until two samples) [s]
        self.n_gaps = 0

    def check(self, t_s: float, max_abs_time_s: float, jump_s: float, outlier_s: float = math.inf) -> str | None:
        """None if the sample is accepted (its time becomes the stream's last), else the flag to raise.

        A stamp more than ``outlier_s`` ahead of the stream's last one is dropped unless the next
        sample confirms it (a real clock jump): one garbage stamp in the future must not block
        the stream until that time.
        """
        if not (isfinite(t_s) and abs(t_s) <= max_abs_time_s):
            return Flag.NAN_INPUT
        if isfinite(self.last_t) and t_s - self.last_t > outlier_s:
            confirmed = isfinite(self.ahead_t) and 0.0 <= t_s - self.ahead_t <= outlier_s
            if not confirmed:
                self.ahead_t = t_s
                return Flag.TIME_JUMP
        self.ahead_t = NAN
        if t_s == self.last_t:
            return Flag.DUPLICATE
        if t_s < self.last_t:
            if self.last_t - t_s > jump_s:
                self.jumped_back = True
            return Flag.TIME_JUMP if self.jumped_back else Flag.OUT_OF_ORDER
        self.jumped_back = False
        gap = self.gap_s = t_s - self.last_t
        self.last_t = t_s
        if gap < math.inf:
            self._measure_period(gap)
        return None

    def _measure_period(self, gap_s: float) -> None:
        """The stream's own rate (issue 11: stale and bridging limits follow it).

        A running mean over the first gaps, then an average of gaps clipped to [0.5, 2] x the
        period, so a dropout or a burst does not move it; a rate change settles in ~20 samples.
        """
        n = self.n_gaps = self.n_gaps + 1
        p = self.period_s
        if n <= PERIOD_WARMUP:
            self.period_s = p + (gap_s - p) / n
        else:
            g = 0.5 * p if gap_s < 0.5 * p else 2.0 * p if gap_s > 2.0 * p else gap_s
            self.period_s = p + (g - p) * PERIOD_GAIN


def learn(prev: float, x: float, dt_s: float, learned_s: float, tau_s: float) -> float:
    """Running mean over the first ``tau_s`` of learning, then an exponential average with that time constant."""
    if not isfinite(prev) or learned_s <= 0.0:
        return x
    k = max(dt_s / tau_s, dt_s / (learned_s + dt_s)) if tau_s > 0 else 1.0
    return prev + (x - prev) * (1.0 if k > 1.0 else k)


def lowpass(prev: float, x: float, dt_s: float, tau_s: float) -> float:
    """First-order low-pass step; the first finite sample (prev nan) is taken as it is."""
    if not isfinite(prev):
        return x
    k = dt_s / tau_s if tau_s > 0 else 1.0
    return prev + (x - prev) * (1.0 if k > 1.0 else k)


class YawMonitor:
    """Yaw-rate spikes and stuck values; the alternative yaw rate (wheel difference or gyro_z)."""

    __slots__ = ("good", "good_t", "last_raw", "same_since", "stuck", "alt", "alt_t", "alt_lp", "alt_k", "alt_learned_s",
                 "gyro_off", "gyro_learned_s", "gyro", "gyro_t")

    def __init__(self) -> None:
        self.good = NAN  # last accepted raw yaw rate [rad/s]
        self.good_t = -math.inf
        self.last_raw = NAN  # last raw value seen (spikes included), for the stuck test
        self.same_since = NAN  # time the raw value stopped changing
        self.stuck = False
        self.alt = NAN  # latest wheel-difference yaw rate [rad/s], offset-free
        self.alt_t = -math.inf
        self.alt_lp = NAN  # its low-passed value (the stuck test compares with this)
        self.alt_k = 0.0  # learned (v_rr - v_rl) / v of straight driving: tyre-radius difference
        self.alt_learned_s = 0.0
        self.gyro_off = 0.0  # learned gyro_z - yaw rate [rad/s]
        self.gyro_learned_s = 0.0
        self.gyro = NAN  # latest offset-corrected gyro_z [rad/s]
        self.gyro_t = -math.inf

    def is_spike(self, t_s: float, r_rps: float, lim: Limits) -> bool:
        """Beyond the physical limit, or changed faster than a car can change its yaw rate."""
        if abs(r_rps) > lim.max_yaw_rate_rps:
            return True
        if isfinite(self.good):
            allowed = lim.yaw_step_allowance_rps + lim.max_yaw_accel_rps2 * (t_s - self.good_t)
            if abs(r_rps - self.good) > allowed:
                return True
        return False

    def accept(self, t_s: float, r_rps: float) -> None:
        self.good, self.good_t = r_rps, t_s

    def update_stuck(self, t_s: float, raw_rps: float, yaw_true_rps: float, lim: Limits) -> bool:
        """Stuck: the identical raw value for longer than yaw_stuck_s while the alternative rate disagrees.

        ``yaw_true_rps`` is the raw value minus the learned drift offset (what DR would integrate).
        Clears as soon as the raw value changes.
        """
        if raw_rps != self.last_raw:
            self.last_raw = raw_rps
            self.same_since = t_s
            self.stuck = False
            return False
        if self.stuck:
            return True
        alt = self.alternative(t_s, lim)
        if t_s - self.same_since > lim.yaw_stuck_s and isfinite(alt) and abs(alt - yaw_true_rps) > lim.yaw_stuck_min_rps:
            self.stuck = True
        return self.stuck

    def alternative(self, t_s: float, lim: Limits) -> float:
        """The best fresh yaw rate not from the yaw-rate sensor (offset-free), or nan."""
        fresh = lim.wheel_timeout_s
        if self.alt_learned_s >= lim.alt_learn_min_s and t_s - self.alt_t <= fresh and isfinite(self.alt_lp):
            return self.alt_lp
        if self.gyro_learned_s >= lim.alt_learn_min_s and t_s - self.gyro_t <= lim.imu_timeout_s and isfinite(self.gyro):
            return self.gyro
        return NAN

    def wheel_rate(self, t_s: float, rl_mps: float, rr_mps: float, reverse: bool, track_m: float, dt_s: float,
                   yaw_true_rps: float, yaw_ok: bool, lim: Limits) -> None:
        """Rear-wheel difference -> yaw rate; learns the tyre-radius difference while the yaw rate is good.

        Speeds written as magnitudes with a reverse flag flip the difference's sign in reverse.
        """
        if not (isfinite(rl_mps) and isfinite(rr_mps)) or track_m <= 0:
            return
        v = 0.5 * (rl_mps + rr_mps)
        sign = -1.0 if reverse and v >= 0.0 else 1.0
        if yaw_ok and abs(v) >= lim.alt_min_speed_mps and not reverse:
            k_obs = (rr_mps - rl_mps - yaw_true_rps * track_m) / v
            self.alt_k = learn(self.alt_k, k_obs, dt_s, self.alt_learned_s, lim.alt_learn_tau_s)
            self.alt_learned_s += dt_s
        r = sign * (rr_mps - rl_mps - self.alt_k * abs(v) * (1.0 if v >= 0 else -1.0)) / track_m
        self.alt = r
        self.alt_lp = lowpass(self.alt_lp if t_s - self.alt_t <= lim.wheel_timeout_s else NAN, r, dt_s, lim.alt_yaw_tau_s)
        self.alt_t = t_s

    def gyro_rate(self, t_s: float, gyro_z_rps: float, dt_s: float, yaw_true_rps: float, yaw_ok: bool, lim: Limits) -> None:
        """IMU gyro_z -> yaw rate; learns its offset against the yaw rate while that is good."""
        if not isfinite(gyro_z_rps):
            return
        if yaw_ok and isfinite(yaw_true_rps):
            self.gyro_off = learn(self.gyro_off, gyro_z_rps - yaw_true_rps, dt_s, self.gyro_learned_s, lim.alt_learn_tau_s)
            self.gyro_learned_s += dt_s
        self.gyro = gyro_z_rps - self.gyro_off
        self.gyro_t = t_s


def median4(values: list[float]) -> float:
    s = sorted(values)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def wheel_outliers(wheels: tuple[float, float, float, float], yaw_rps: float, track_m: float, lim: Limits) -> list[int]:
    """Indices (fl, fr, rl, rr = 0..3) of wheels that disagree with the median of the others.

    The tolerance allows the left/right difference of a turn, |yaw rate| x track; the
    front wheels' longer path (r L)^2 / 2v stays inside glitch_abs_mps at parking speeds.
    """
    cfg = lim.cfg
    finite = [w for w in wheels if isfinite(w) and abs(w) <= cfg.max_speed_mps]
    if len(finite) < 3:
        return [i for i, w in enumerate(wheels) if not (isfinite(w) and abs(w) <= cfg.max_speed_mps)]
    med = median4(finite)
    turn = abs(yaw_rps) * track_m if isfinite(yaw_rps) else 0.0
    tol = cfg.glitch_abs_mps + cfg.glitch_frac * abs(med) + turn
    return [i for i, w in enumerate(wheels) if not (isfinite(w) and abs(w - med) <= tol)]


PARTNER: Final = (1, 0, 3, 2)  # the other wheel on the same axle
SAME_SIDE: Final = (2, 3, 0, 1)  # the wheel on the same side of the other axle
RIGHT: Final = (False, True, False, True)


def repair_wheels(wheels: tuple[float, float, float, float], bad: list[int],
                  axle_diff_mps: tuple[float, float]) -> tuple[float, float, float, float] | None:
    """Rebuild each bad wheel from its axle partner and that axle's last good right-minus-left difference
    (``axle_diff_mps``: front, rear), else from the same side of the other axle; None if impossible.

    Only the wheels' own history is used, so the result does not depend on how the yaw-rate
    samples interleave with the wheel samples.
    """
    out = list(wheels)
    for i in bad:
        j = PARTNER[i]
        if j not in bad:
            diff = axle_diff_mps[0 if i < 2 else 1]
            out[i] = out[j] + (diff if RIGHT[i] else -diff)
        elif SAME_SIDE[i] not in bad:
            out[i] = out[SAME_SIDE[i]]
        else:
            return None
    return out[0], out[1], out[2], out[3]


class DropoutMonitor:
    """Wheel speed to zero while moving: the fall is faster than any tyre can brake."""

    __slots__ = ("good", "good_t", "held", "held_since", "held_speed")

    def __init__(self) -> None:
        self.good = NAN  # last believed speed [m/s]
        self.good_t = -math.inf
        self.held = False
        self.held_since = NAN
        self.held_speed = NAN

    def check(self, t_s: float, v_mps: float, v_ref_mps: float, imu_calm: bool, lim: Limits) -> tuple[float, bool]:
        """(speed to use, bridged?). ``v_ref_mps``: the latest fix-to-fix GNSS speed (nan if none is fresh).

        A GNSS that says the car stopped, or an IMU that sees the braking (``imu_calm`` False), vetoes a
        dropout: the hard stop is then real. A fix-to-fix speed near the wheels' ends it.
        """
        gnss_moving = not isfinite(v_ref_mps) or abs(v_ref_mps) > lim.dropout_release_mps
        if self.held:
            ref = v_ref_mps if isfinite(v_ref_mps) else self.held_speed
            if abs(abs(v_mps) - abs(ref)) <= lim.dropout_release_mps or t_s - self.held_since > lim.max_bridge_s:
                self.held = False
            else:
                return (math.copysign(abs(ref), self.held_speed) if isfinite(v_ref_mps) else self.held_speed), True
        elif isfinite(self.good) and gnss_moving and imu_calm:
            dt = t_s - self.good_t
            if dt > 0 and (abs(self.good) - abs(v_mps)) / dt > lim.max_decel_mps2 and abs(self.good) - abs(v_mps) > lim.dropout_release_mps:
                self.held, self.held_since, self.held_speed = True, t_s, self.good
                return self.good, True
        self.good, self.good_t = v_mps, t_s
        return v_mps, False


class ClockOffsetMonitor:
    """GNSS-vs-CAN clock offset from speeds: a fix stamped tau late shows v_gnss = v - a tau.

    Regression of y = v_wheel - v_gnss on (v_wheel, a): the v term absorbs a wheel-scale
    residual, the a term is the offset. Exponential forgetting keeps it current.
    """

    __slots__ = ("s_vv", "s_va", "s_aa", "s_vy", "s_ay", "n_w", "last_v", "last_t", "offset_s")

    def __init__(self) -> None:
        self.s_vv = self.s_va = self.s_aa = self.s_vy = self.s_ay = self.n_w = 0.0
        self.last_v = NAN
        self.last_t = NAN
        self.offset_s = NAN

    def add(self, t_mid_s: float, v_wheel_mps: float, v_gnss_mps: float, lim: Limits) -> None:
        cfg = lim.cfg
        if isfinite(self.last_t) and 0 < t_mid_s - self.last_t <= 2 * cfg.clock_window_s:
            dt = t_mid_s - self.last_t
            a = (v_wheel_mps - self.last_v) / dt
            if abs(a) > cfg.max_decel_mps2:  # beyond what a car does: a speed glitch, no clock information
                self.last_v, self.last_t = v_wheel_mps, t_mid_s
                return
            f = math.exp(-dt / cfg.clock_tau_s)
            y = v_wheel_mps - v_gnss_mps
            v = v_wheel_mps
            self.s_vv = f * self.s_vv + v * v
            self.s_va = f * self.s_va + v * a
            self.s_aa = f * self.s_aa + a * a
            self.s_vy = f * self.s_vy + v * y
            self.s_ay = f * self.s_ay + a * y
            self.n_w = f * self.n_w + 1.0
            det = self.s_vv * self.s_aa - self.s_va * self.s_va
            # judged only with enough acceleration seen (rms over the window) and a well-posed 2x2 system
            if (self.n_w >= cfg.clock_min_pairs and self.s_aa >= cfg.clock_min_info_mps2 ** 2 * self.n_w
                    and det > 1e-9 * self.s_vv * self.s_aa):
                self.offset_s = (self.s_vv * self.s_ay - self.s_va * self.s_vy) / det
        self.last_v, self.last_t = v_wheel_mps, t_mid_s

    def shift(self, delta_s: float) -> None:
        """The latency in use grew by delta_s: re-express the stored pairs against it, so offset_s stays the
        residual (y = v_wheel - v_gnss loses a x delta_s; the regression's solution drops by exactly delta_s)."""
        self.s_ay -= delta_s * self.s_aa
        self.s_vy -= delta_s * self.s_va
        if isfinite(self.offset_s):
            self.offset_s -= delta_s


class EventFlags:
    """Flags raised by single events (a spike, a dropped sample): shown for flag_hold_s after the last one."""

    __slots__ = ("last", "n_raised")

    def __init__(self) -> None:
        self.last: dict[str, float] = {}
        self.n_raised = 0  # counts every raise, so a reader can tell whether anything changed

    def raise_(self, flag: str, t_s: float) -> None:
        self.n_raised += 1
        if isfinite(t_s):
            prev = self.last.get(flag, -math.inf)
            self.last[flag] = t_s if t_s > prev else prev
        else:  # a sample without a usable time: shown from the engine's current time on
            self.last[flag] = math.inf

    def active(self, t_s: float, hold_s: float) -> list[str]:
        if not isfinite(t_s):  # no step yet: everything raised so far
            return list(self.last)
        out = []
        for flag, t_last in self.last.items():
            if t_last == math.inf:
                self.last[flag] = t_s  # pinned to the first time it is looked at
                t_last = t_s
            if t_s - t_last <= hold_s:
                out.append(flag)
        return out

"""The parameter sections: what every estimator parameter is (name with its unit, default, meaning, range).

One frozen dataclass per paper section; each checks its own fields when it is
built (types and the ranges of :mod:`rtkdr.core.ranges`). :class:`rtkdr.core.config.Params`
holds one of each and is how parameters are built, overridden and shown.
Standard library only.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from rtkdr.core.ranges import range_error


class ConfigError(ValueError):
    """A bad parameter file or override, naming the key."""


_TYPES: dict[str, tuple[type, ...]] = {"bool": (bool,), "int": (int,), "float": (int, float), "str": (str,), "tuple[int, ...]": (tuple,)}


def _field_problems(section: str, obj: Any) -> list[str]:
    """Type and range problems of one section's fields (core/ranges.py has the ranges)."""
    out = []
    for f in dataclasses.fields(obj):
        key, value = f"{section}.{f.name}", getattr(obj, f.name)
        want = _TYPES.get(str(f.type))
        wrong = want is not None and (not isinstance(value, want) or (bool not in want and isinstance(value, bool)))
        if not wrong and str(f.type) == "tuple[int, ...]":
            wrong = not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        if wrong:
            out.append(f"{key} must be {f.type} like {_toml_value(f.default)}, got {value!r}")
            continue
        problem = range_error(key, value)
        if problem:
            out.append(problem)
    return out


class _Section:
    """Every section checks its own fields when it is built (also alone: ``VehicleConfig(speed_source="x")`` fails)."""

    def __post_init__(self) -> None:
        problems = _field_problems(_SECTION_NAMES[type(self)], self)
        if problems:
            raise ConfigError("; ".join(problems) + " (rtkdr params lists every range)")


def _p(default: Any, doc: str, unit: str = "") -> Any:
    """A config field with its documentation (read by ``Params.describe``).

    ``unit``: where the name's suffix does not say the true unit (densities,
    random walks, per-metre rates: ``_dps`` of a random walk is deg/s/sqrt(s));
    else the suffix's unit (:func:`unit_of`).
    """
    meta = {"doc": doc, "unit": unit} if unit else {"doc": doc}
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default=value, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class VehicleConfig(_Section):
    speed_source: str = _p("rear", "which wheels give the vehicle speed: rear | front | all (reference point: rear-axle centre)")
    ticks_per_rev: float = _p(0.0, "wheel pulses per revolution (needed for tick counters)")
    wheel_circumference_m: float = _p(0.0, "nominal rolling circumference for tick counters")
    ticks_wrap: float = _p(0.0, "tick counter modulus (e.g. 65536); 0 = counters never wrap")
    max_gap_s: float = _p(0.5, "a speed-sensor gap longer than this is bridged at the last speed and counted")
    track_width_m: float = _p(1.6, "rear track width: yaw rate from the rear wheel-speed difference (drive.toml [vehicle] track_width_m)")


@dataclass(frozen=True)
class SlopeConfig(_Section):
    """3.1: road slope from accelerometers and the pitch gyro."""

    enabled: bool = _p(True, "estimate the road slope (False: level road assumed)")
    tau_s: float = _p(1.0, "complementary-filter time constant at zero acceleration (accelerometer weight a = dt/tau)")
    accel_ref_mps2: float = _p(0.5, "acceleration at which the accelerometer weight halves (a ~ 1/|acc|, acc = max of whpAcc and the IMU-seen acceleration)")
    whp_acc_tau_s: float = _p(0.05, "low-pass time constant of the wheel-derived acceleration whpAcc")
    disagreement_gain: float = _p(3.0, "extra weight drop per m/s^2 that whpAcc and the IMU-seen acceleration disagree", unit="1/(m/s^2)")


@dataclass(frozen=True)
class DrConfig(_Section):
    """3.2: dead reckoning."""

    yaw_rate_timeout_s: float = _p(0.5, "a yaw-rate sample older than this is stale: heading held, fault counted")
    history_s: float = _p(4.0, "odometry pose history kept to place GNSS fixes in time")
    wheel_latency_s: float = _p(0.0, "wheel-speed samples stamped this long after the instant they describe (CAN latency)")
    yaw_rate_latency_s: float = _p(0.0, "yaw-rate samples stamped this long after the instant they describe")
    imu_latency_s: float = _p(0.0, "IMU samples stamped this long after the instant they describe")


@dataclass(frozen=True)
class GnssConfig(_Section):
    std_single_m: float = _p(2.5, "1-sigma horizontal std assumed for a single fix without a receiver std")
    std_dgnss_m: float = _p(1.0, "... for a DGNSS fix without a receiver std")
    std_float_m: float = _p(0.3, "... for an RTK float fix without a receiver std")
    std_fixed_m: float = _p(0.03, "... for an RTK fixed fix without a receiver std")
    min_std_m: float = _p(0.01, "floor on any receiver std (receivers under-report)")
    latency_s: float = _p(0.0, "receiver latency: a fix stamped t is valid at t - latency")
    lever_arm_x_m: float = _p(0.0, "antenna position ahead of the reference point (vehicle x)")
    lever_arm_y_m: float = _p(0.0, "antenna position left of the reference point (vehicle y)")
    position_fixes: tuple[int, ...] = _p((1, 2, 4, 5), "fix codes whose positions may be blended (3.5.2)")
    heading_fixes: tuple[int, ...] = _p((1, 2, 4, 5), "fix codes whose positions may give a heading (3.3, 3.5.1)")
    timeout_s: float = _p(1.0, "no GNSS applied for this long: the output is dead reckoning (mode dr)")
    max_epoch_gap_s: float = _p(1.5, "fixes further apart than this do not form a heading fit")

    def default_std_m(self, fix: int) -> float:
        """The 1-sigma horizontal std [m] assumed for a fix of this GGA quality code without a receiver std."""
        return {1: self.std_single_m, 2: self.std_dgnss_m, 5: self.std_float_m, 4: self.std_fixed_m}.get(int(fix), self.std_single_m)

@dataclass(frozen=True)
class ValidationConfig(_Section):
    """3.3: GPS heading and interval-DR validation."""

    fit_points: int = _p(5, "GNSS fixes in the heading curve fit (tangent at the middle one)")
    min_speed_mps: float = _p(2.0, "fitted speed below which no GPS heading is formed")
    min_baseline_m: float = _p(1.0, "fitted span of the fixes below which no GPS heading is formed")
    max_heading_noise_deg: float = _p(1.0, "the heading fit reaches back until sqrt(2) x std / fitted span is below this (or max_fit_s, max_fit_points)")
    lookback_s: float = _p(1.0, "interval DR is replayed from the newest epoch at least this old")
    max_error_m: float = _p(0.5, "interval-DR vs GNSS error below which an epoch agrees")
    error_per_m: float = _p(0.01, "allowed error growth per metre of replayed distance", unit="m/m")
    consecutive_epochs: int = _p(3, "epochs in a row that must agree before GNSS is trusted")
    std_factor: float = _p(1.5, "the agreement threshold also allows this x hypot(std now, std at the base) (metre-level fixes)")
    max_heading_std_deg: float = _p(10.0, "a GPS heading whose std (sqrt(2) x std / fitted span) exceeds this is not used")
    max_fit_s: float = _p(10.0, "longest time a heading fit reaches back to get the baseline its std needs")
    max_fit_points: int = _p(25, "most fixes in one heading fit")
    replay_fused_heading: bool = _p(False, "ekf: also replay from the fused heading and keep the worse error, as the paper fusion always does (catches ramps; a wrong heading can lock GNSS out)")
    ring_epochs: int = _p(64, "GNSS epochs kept in the interval-DR ring buffer")


@dataclass(frozen=True)
class DriftConfig(_Section):
    """3.4.1: yaw-rate drift offset, binary I-controller (adaptive step)."""

    enabled: bool = _p(True, "learn the yaw-rate offset while GNSS is trusted")
    window_s: float = _p(2.0, "time between offset updates (and the shortest comparison)")
    baseline_s: float = _p(6.0, "longest span of trusted GPS headings a comparison reaches back over (12 s oscillated in simulation)")
    min_distance_m: float = _p(10.0, "minimum distance driven in a window")
    step_init_dps: float = _p(0.05, "first controller step")
    step_min_dps: float = _p(0.0005, "smallest step (resolution once settled)")
    step_max_dps: float = _p(0.1, "largest step")
    max_offset_dps: float = _p(3.0, "offset limit")
    settled_flips: int = _p(6, "sign reversals after which the offset counts as settled")
    standstill_tau_s: float = _p(5.0, "time constant of offset learning at standstill (rate observed directly)")


@dataclass(frozen=True)
class MountConfig(_Section):
    """3.4.2: IMU mount pitch angle, binary I-controller.

    The paper compares the wheel+IMU displacement with the GPS displacement. The
    horizontal part sees the mount angle only through cos(slope) (second order,
    and confounded with the wheel scale), so the comparison is made on the
    vertical part: wheel distance x sin(slope) against the GNSS height change.
    """

    enabled: bool = _p(True, "learn the IMU mount pitch while GNSS is trusted")
    window_m: float = _p(60.0, "distance over which climbs are compared (shorter than the slope filter's lag at highway speed oscillates)")
    fixes: tuple[int, ...] = _p((4, 5), "fix codes whose heights are good enough (RTK)")
    step_init_deg: float = _p(0.2, "first controller step")
    step_min_deg: float = _p(0.005, "smallest step")
    step_max_deg: float = _p(0.2, "largest step (larger steps outrun the slope filter's lag and oscillate)")
    max_deg: float = _p(10.0, "mount-angle limit")
    settled_flips: int = _p(6, "sign reversals after which the mount angle counts as settled")


@dataclass(frozen=True)
class ScaleConfig(_Section):
    """Wheel distance scale (effective tyre circumference), binary I-controller."""

    enabled: bool = _p(True, "learn the wheel scale from trusted GNSS chords")
    window_m: float = _p(50.0, "chord length over which DR and GNSS displacements are compared")
    min_chord_frac: float = _p(0.98, "window used only if chord / path >= this (nearly straight)")
    step_init_frac: float = _p(0.002, "first controller step")
    step_min_frac: float = _p(0.00005, "smallest step")
    step_max_frac: float = _p(0.01, "largest step")
    max_error_frac: float = _p(0.1, "limit on |scale - 1|")
    settled_flips: int = _p(6, "sign reversals after which the scale counts as settled")


@dataclass(frozen=True)
class LatencyConfig(_Section):
    """Receiver latency estimation (beyond the paper), binary I-controller on top of gnss.latency_s."""

    enabled: bool = _p(True, "estimate the residual GNSS latency (ekf: a filter state; paper: the binary controller below while accelerating, biased on some simulated drives)")
    min_accel_mps2: float = _p(0.5, "acceleration below which the speeds carry no latency information")
    paper_controller: bool = _p(False, "paper fusion: run the binary latency controller below (biased on some simulated drives: off by default)")
    deadband_s: float = _p(0.04, "ekf: a total latency below this is held at zero (the clock regression reads up to ~0.03 s on clean simulated drives: float fixes, slope filter)")
    speed_window_s: float = _p(0.1, "half-window of the wheel speed compared with the GNSS speed at an epoch")
    step_init_s: float = _p(0.005, "first controller step")
    step_min_s: float = _p(0.0005, "smallest step")
    step_max_s: float = _p(0.01, "largest step (a large step jitters the fix times it estimates)")
    max_abs_s: float = _p(0.5, "latency estimate limit (either sign)")


@dataclass(frozen=True)
class FusionConfig(_Section):
    """3.5.1 heading blending and 3.5.2 position blending."""

    method: str = _p("ekf", "fusion of DR and GNSS: ekf (fixes weighted by their std against DR's covariance; default: holds on metre-level, 1 Hz and std-reporting receivers) | paper (the 3.5 blend) | graph (a fixed-lag factor graph on GTSAM, the Kalman filter as its front end; needs the [graph] extra)")
    heading_time_const_s: float = _p(10.0, "time since the last heading update that gives full GPS weight")
    heading_dist_const_m: float = _p(300.0, "distance since the last heading update that gives full GPS weight")
    heading_min_ratio: float = _p(0.02, "blend ratio floor per accepted GPS heading")
    heading_max_ratio: float = _p(0.5, "blend ratio ceiling")
    heading_consistency_deg: float = _p(2.0, "GPS heading must agree with the DR-propagated previous one within this")
    heading_consistent_epochs: int = _p(2, "consecutive consistent GPS headings before blending")
    blend_time_s: float = _p(0.5, "a position correction converges linearly in about this time")
    min_correction_mps: float = _p(0.05, "slowest convergence speed")
    max_correction_mps: float = _p(2.0, "fastest convergence speed: bounds every output step")
    max_correction_step_m: float = _p(0.2, "largest correction applied in one output step, at any sensor rate (no jumps)")
    converged_m: float = _p(0.05, "remaining correction below which the mode is gnss, not blend")
    gate_sigma: float = _p(4.0, "innovation gate: |GNSS - output| <= gate_sigma * sqrt(std^2 + h_std^2) + margin")
    gate_margin_m: float = _p(0.3, "innovation gate margin")
    latch_sigma: float = _p(3.0, "after a validation failure: |GNSS - output| <= latch_sigma * h_std + margin (receiver std ignored)")
    latch_small_m: float = _p(1.0, "after a validation failure, a correction above latch_sigma x receiver std + this ...")
    latch_confirm_s: float = _p(30.0, "... needs GNSS trusted without a break for this long (longer than a multipath plateau)")
    gate_reset_s: float = _p(60.0, "trusted fixes gated this long in a row open the gate (recovery if h_std was too small)")


@dataclass(frozen=True)
class EkfConfig(_Section):
    """The error-state Kalman filter that weights each fix against DR (core/ekf.py; beyond the paper)."""

    pos_noise_m2_per_m: float = _p(0.0004, "position random-walk variance per metre driven (wheel slip, lateral slip, road bumps)", unit="m^2/m")
    yaw_noise_dps: float = _p(0.05, "yaw-rate white noise density, i.e. a heading random walk [deg/sqrt(s)]", unit="deg/s/sqrt(Hz)")
    offset_walk_dps: float = _p(0.001, "yaw-rate offset random walk", unit="deg/s/sqrt(s)")
    scale_walk_frac: float = _p(0.00002, "wheel-scale random walk", unit="1/sqrt(s)")
    latency_walk_s: float = _p(0.0002, "GNSS latency random walk", unit="s/sqrt(s)")
    initial_offset_std_dps: float = _p(1.0, "yaw-rate offset std at a cold start (offsets of +/-1.5 deg/s are common)")
    initial_scale_std_frac: float = _p(0.03, "wheel-scale std at a cold start")
    initial_latency_std_s: float = _p(0.1, "GNSS latency std at a cold start (receiver-to-CAN clock offsets of 0-0.3 s)")
    calibrated_offset_std_dps: float = _p(0.05, "yaw-rate offset std when a calibration file is loaded")
    calibrated_scale_std_frac: float = _p(0.003, "wheel-scale std when a calibration file is loaded")
    calibrated_latency_std_s: float = _p(0.02, "GNSS latency std when a calibration file is loaded")
    standstill_offset_std_dps: float = _p(0.02, "offset std after the rate has been observed at rest (standstill.min_duration_s and longer)")
    gate_chi2: float = _p(16.0, "innovation gate: squared Mahalanobis distance of a fix (2 dof; 16 = 1 in 3000 for a white error)")
    latch_max_multipath_m: float = _p(25.0, "after a validation failure, an RTK fix further than this from DR is not a multipath plateau: DR's covariance alone decides (as for metre-level fixes)")
    latch_chi2: float = _p(6.0, "after a validation failure, a correction beyond an RTK fix's own error needs a GPS heading applied since and a squared Mahalanobis distance below this (2 dof; 6 = 5 %), or fusion.latch_confirm_s of consistency")
    corr_time_fixed_s: float = _p(0.0, "time constant of the GNSS bias states (Gauss-Markov) for RTK fixed fixes; 0 = their error is white")
    corr_time_float_s: float = _p(30.0, "... for RTK float fixes")
    corr_time_other_s: float = _p(30.0, "... for DGNSS and single fixes (canyons bias them to one side for tens of seconds)")
    corr_share: float = _p(0.99, "share of a fix's variance that is bias (correlated over corr_time), the rest white noise")
    adapt_epochs: int = _p(30, "fixes over which the observed innovation spread adapts the fix weights (R inflation)")
    max_inflation: float = _p(25.0, "largest inflation of a fix's variance from its observed spread")
    min_inflation_default_std: float = _p(0.1, "smallest inflation of a fix type's default std (no std reported: the default is a guess; a reported std is never deflated)")
    heading_consistent_fits: int = _p(1, "GPS headings (non-overlapping fits) that must agree with the one before, carried by DR, before one is applied")
    reanchor_s: float = _p(45.0, "GNSS self-consistent (3.3 trusted) but gated this long in a row: DR is judged wrong, the covariance opens")
    max_correction_mps: float = _p(10.0, "fastest convergence of a correction (a 100 m re-anchor closes in 10 s; fusion.max_correction_step_m bounds each step)")
    reset_s: float = _p(120.0, "usable fixes refused this long for any reason: heading and offset variances back to their cold priors")


@dataclass(frozen=True)
class GraphConfig(_Section):
    """The factor graph on GTSAM (rtkdr.graph: rtkdr run --smooth; beyond the paper, docs/algorithm.md).

    The receiver error budgets split a fix's reported variance into a slow bias (Gauss-Markov, time constant
    tau) and white noise. Their sources, not fitted to any benchmark: single point and DGNSS errors are
    dominated by ionosphere/troposphere residuals and orbit/clock errors that change over minutes (Misra &
    Enge, GPS, ch. 5; Kaplan & Hegarty, ch. 7: correlation times of several minutes), with multipath that
    holds for tens of seconds in a street; RTK float is an ambiguity still settling (tens of seconds); RTK
    fixed is left with carrier multipath, correlated over seconds."""

    smoother: str = _p("graph", "rtkdr run --smooth: graph (the batch factor graph) | rts (the Kalman filter's RTS backward pass)")
    node_spacing_s: float = _p(0.2, "longest time between two pose nodes (nodes also at every fix)")
    lag_s: float = _p(5.0, "fusion.method = graph: the window the causal graph keeps revisable (older nodes are marginalised)")
    start_heading_std_deg: float = _p(5.0, "fusion.method = graph: the graph starts once the DR laid onto the fixes so far fixes the heading to this 1-sigma")
    bias_spacing_s: float = _p(5.0, "time each yaw-rate offset / wheel scale node covers")
    gnss_bias_spacing_s: float = _p(1.0, "time each GNSS error bias node covers")
    robust: str = _p("gnc", "robust scheme on the fixes: gnc (Geman-McClure graduated from the causal run's start) | none (least squares)")
    robust_k: float = _p(3.0, "kernel width in sigmas of a fix's white error (Geman-McClure: a fix this far out weighs a quarter)")
    robust_stages: int = _p(4, "stages of the graduated kernel (its width halves each stage down to robust_k)")
    max_std_factor: float = _p(25.0, "largest scaling of a code (single/DGNSS) fix's std by its fixes' spread: a 50 m reflection in a street canyon against the ~2 m a single-point receiver reports in open sky")
    max_std_factor_rtk: float = _p(5.0, "... of an RTK fix's: a carrier fix is right to its std or wrong by metres (a wrong integer fix: the robust kernel's case, not a std to scale)")
    variance_window_s: float = _p(30.0, "window over which the fixes' spread checks the receiver's std (a posteriori variance factor)")
    max_iterations: int = _p(30, "Gauss-Newton iterations per pass at most")
    doppler_speed_std_mps: float = _p(0.1, "1-sigma of a receiver's Doppler speed (u-blox M8/F9 datasheets: 0.05 m/s; doubled for a car's antenna mount): the course and speed factors")
    course_floor_deg: float = _p(0.5, "floor on a course's 1-sigma (the receiver's velocity filter and its time tag)")
    course_min_speed_mps: float = _p(3.0, "speed below which the receiver's course and speed are not used (the course of a slow antenna is noise)")
    bias_share_metre: float = _p(0.7, "share of a single/DGNSS fix's variance that is slow bias (the rest white)")
    bias_tau_metre_s: float = _p(120.0, "time constant of a single/DGNSS fix's bias")
    bias_share_float: float = _p(0.6, "... of an RTK float fix's variance")
    bias_tau_float_s: float = _p(30.0, "... of an RTK float fix's bias")
    bias_share_fixed: float = _p(0.3, "... of an RTK fixed fix's variance")
    bias_tau_fixed_s: float = _p(5.0, "... of an RTK fixed fix's bias")

    def budget(self, fix: int) -> tuple[float, float]:
        """(bias share of the variance [1], bias time constant [s]) for a GGA fix code."""
        if int(fix) == 4:
            return self.bias_share_fixed, self.bias_tau_fixed_s
        if int(fix) == 5:
            return self.bias_share_float, self.bias_tau_float_s
        return self.bias_share_metre, self.bias_tau_metre_s


@dataclass(frozen=True)
class ErrorConfig(_Section):
    """3.5.3: the DR error estimate."""

    distance_error_frac: float = _p(0.003, "position error growth per metre driven while the wheel scale is not yet settled")
    calibrated_distance_error_frac: float = _p(0.0007, "... once the wheel-scale controller has settled")
    heading_drift_dps: float = _p(0.01, "heading error growth: expected residual yaw-rate offset error")
    initial_heading_std_deg: float = _p(2.0, "heading std right after initialisation")
    min_heading_std_deg: float = _p(0.05, "heading std floor after a GPS heading update")
    heading_epochs: int = _p(10, "recent GPS headings whose spread sets the heading std")
    stale_yaw_heading_dps: float = _p(5.0, "heading error growth while the yaw rate is stale (unobserved turning)")


@dataclass(frozen=True)
class StandstillConfig(_Section):
    speed_mps: float = _p(0.05, "wheel speed below which the car may be standing")
    min_duration_s: float = _p(0.5, "time below that speed before standstill is declared")
    max_gyro_dps: float = _p(3.0, "IMU pitch rate above which the car is not standing still (where an IMU exists)")


@dataclass(frozen=True)
class MonitorConfig(_Section):
    """Sensor fault detection and handling (docs/faults.md): plausibility limits and time-outs."""

    max_abs_time_s: float = _p(1e10, "a time stamp beyond +/- this (year 2286 in unix seconds) is not a time: sample dropped")
    time_outlier_s: float = _p(10.0, "a stamp this far ahead of its stream's last one is dropped unless the next one confirms the jump")
    time_jump_s: float = _p(0.5, "a sample this much older than its stream's last one is a backwards time jump (less: out of order)")
    flag_hold_s: float = _p(1.0, "an event flag (spike, glitch, duplicate, ...) stays in the faults column this long")
    max_speed_mps: float = _p(100.0, "wheel speed above this (360 km/h) is implausible: treated as a glitch / dropped")
    max_yaw_rate_dps: float = _p(120.0, "yaw rate beyond this is a spike (a car at its grip limit stays well below)")
    max_yaw_accel_dps2: float = _p(300.0, "yaw-rate change faster than this (beyond the step allowance) is a spike")
    yaw_step_allowance_dps: float = _p(1.0, "yaw-rate change always accepted between two samples (quantisation, noise)")
    yaw_stuck_s: float = _p(0.5, "identical raw yaw-rate values for this long, while the wheels/gyro disagree: stuck")
    yaw_stuck_min_dps: float = _p(1.0, "disagreement of the low-passed wheel/gyro yaw rate with a frozen yaw rate that makes it stuck")
    alt_yaw_tau_s: float = _p(0.5, "low-pass time constant of the wheel-difference / gyro yaw rate (noise)")
    alt_learn_tau_s: float = _p(30.0, "time constant (running mean before) of learning the wheel-difference scale and gyro offset against the yaw rate")
    alt_learn_min_s: float = _p(10.0, "learning time before the wheel/gyro yaw rate may replace the yaw-rate sensor")
    alt_min_speed_mps: float = _p(3.0, "speed below which the wheel-difference scale is not learned")
    substitute_heading_dps: float = _p(0.3, "extra heading error growth while the yaw rate comes from the wheels or the gyro")
    wheel_timeout_s: float = _p(0.2, "speed sensor silent this long: the engine steps on the yaw/IMU samples at a bridged speed")
    bridge_rate_hz: float = _p(50.0, "highest rate of those bridging steps")
    max_decel_mps2: float = _p(15.0, "wheel speed falling faster than this (beyond tyre grip) is a dropout: bridged at the last speed")
    dropout_release_mps: float = _p(1.0, "a dropout ends when the wheels read within this of the bridged (or GNSS) speed")
    max_bridge_s: float = _p(10.0, "a dropout bridged longer than this: the wheels are believed again")
    bridge_accel_mps2: float = _p(0.5, "speed uncertainty growth while the speed is bridged: the position error grows by this x time x dt")
    glitch_abs_mps: float = _p(0.3, "one of four wheels further than this + glitch_frac x median (+ turn allowance) from the median: glitch")
    glitch_frac: float = _p(0.05, "relative part of the four-wheel outlier tolerance (real wheels spread ~4 % over bumps)")
    imu_acc_rail_mps2: float = _p(19.0, "|acc| at or above this: accelerometer saturated (2 g parts clip at 19.6 m/s^2)")
    imu_gyro_rail_dps: float = _p(240.0, "|gyro| at or above this: gyro saturated (250 deg/s parts)")
    imu_saturation_hold_s: float = _p(0.5, "slope update frozen this long after the last saturated IMU sample (clipped vibration)")
    imu_timeout_s: float = _p(0.5, "IMU silent this long: flagged stale (slope held)")
    gnss_frozen_speed_mps: float = _p(1.0, "a bitwise repeated GNSS position while the wheels read above this: frozen fix, dropped")
    max_plane_coord_m: float = _p(1e7, "a GNSS plane coordinate beyond this is out of any projection's range: dropped")
    clock_window_s: float = _p(1.0, "GNSS chord speed over about this long is compared with the wheels (clock-offset check)")
    clock_tau_s: float = _p(20.0, "forgetting time constant of the clock-offset regression")
    clock_min_pairs: int = _p(30, "speed comparisons (forgetting-weighted) before the clock offset is judged")
    clock_min_info_mps2: float = _p(0.5, "rms acceleration seen in the regression below which the clock offset is not judged")
    clock_max_residual_mps: float = _p(1.5, "a wheel-vs-GNSS speed difference beyond this is a GNSS error, not a clock offset: not used")
    max_clock_offset_s: float = _p(0.1, "estimated GNSS-vs-CAN clock offset beyond this: flagged clock-offset")


@dataclass(frozen=True)
class ProjectionConfig(_Section):
    crs: str = _p("tm", "plane for positions: tm (centred on the drive) | utm | any pyproj CRS, e.g. EPSG:5186")


SECTIONS: dict[str, type] = {
    "vehicle": VehicleConfig,
    "slope": SlopeConfig,
    "dr": DrConfig,
    "gnss": GnssConfig,
    "validation": ValidationConfig,
    "drift": DriftConfig,
    "mount": MountConfig,
    "scale": ScaleConfig,
    "latency": LatencyConfig,
    "fusion": FusionConfig,
    "ekf": EkfConfig,
    "graph": GraphConfig,
    "error": ErrorConfig,
    "standstill": StandstillConfig,
    "monitor": MonitorConfig,
    "projection": ProjectionConfig,
}

_SECTION_NAMES: dict[type, str] = {cls: name for name, cls in SECTIONS.items()}

UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_dps2", "deg/s^2"),
    ("_mps2", "m/s^2"),
    ("_mps", "m/s"),
    ("_dps", "deg/s"),
    ("_deg", "deg"),
    ("_frac", "1"),
    ("_hz", "Hz"),
    ("_m", "m"),
    ("_s", "s"),
)


def unit_of(name: str) -> str:
    """The unit implied by a field name's suffix ('' when dimensionless or a count)."""
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)

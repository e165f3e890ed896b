"""The valid range of every estimator parameter, checked when :class:`rtkdr.core.config.Params` is built.

``RANGES`` maps a dotted key to its range, written as it is shown by ``rtkdr
params`` (and so documented there):

- numbers: an interval ``[lo, hi]``, ``(lo, hi]``, ... (round bracket = bound
  excluded; ``inf`` allowed); integer parameters also must be whole
  (``Params`` checks the type), ``odd in [lo, hi]`` also odd;
- words: the choices ``a | b | c``;
- ``true | false`` for switches; ``fix codes in [0, 8]`` for lists of GGA fix codes;
- ``tm | utm | a projected CRS pyproj knows`` for the plane (pyproj checks it when the plane is made).

``ORDER`` lists pairs that must be in order (a controller's smallest step
below its largest, ...): :func:`order_errors` checks them on a whole Params.

A new parameter gets its line here (tests/test_params_ranges.py fails for a
parameter without one); a parameter without a line is not range-checked.
This is the one list: ``Params`` (core/config.py) enforces it however it is
built, ``rtkdr params`` and the studio show it.
Standard library only: the core imports with numpy alone.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from typing import Any

RANGES: dict[str, str] = {
    "ekf.heading_consistent_fits": "[1, 100]",
    "fusion.max_correction_step_m": "(0, 1000]",
    "latency.deadband_s": "[0, 1]",
    "ekf.reset_s": "(0, 86400]",
    "graph.smoother": "graph | rts",
    "graph.node_spacing_s": "(0, 10]",
    "graph.lag_s": "(0, 600]",
    "graph.start_heading_std_deg": "(0, 90]",
    "graph.bias_spacing_s": "(0, 3600]",
    "graph.gnss_bias_spacing_s": "(0, 3600]",
    "graph.robust": "gnc | none",
    "graph.variance_window_s": "(0, 86400]",
    "graph.robust_stages": "[1, 30]",
    "graph.max_std_factor": "[1, 1000]",
    "graph.max_std_factor_rtk": "[1, 1000]",
    "graph.doppler_speed_std_mps": "(0, 100]",
    "graph.course_floor_deg": "(0, 180]",
    "graph.course_min_speed_mps": "[0, 100]",
    "graph.robust_k": "(0, 100]",
    "graph.max_iterations": "[1, 1000]",
    "graph.bias_share_metre": "[0, 1)",
    "graph.bias_tau_metre_s": "(0, 86400]",
    "graph.bias_share_float": "[0, 1)",
    "graph.bias_tau_float_s": "(0, 86400]",
    "graph.bias_share_fixed": "[0, 1)",
    "graph.bias_tau_fixed_s": "(0, 86400]",
    "ekf.max_correction_mps": "(0, 1000]",
    "latency.paper_controller": "true | false",
    "vehicle.speed_source": "rear | front | all",
    "vehicle.ticks_per_rev": "[0, 10000]",
    "vehicle.wheel_circumference_m": "[0, 10]",
    "vehicle.ticks_wrap": "[0, 4294967296]",
    "vehicle.max_gap_s": "(0, 3600]",
    "vehicle.track_width_m": "(0, 5]",
    "slope.enabled": "true | false",
    "slope.tau_s": "(0, 3600]",
    "slope.accel_ref_mps2": "(0, 100]",
    "slope.whp_acc_tau_s": "(0, 3600]",
    "slope.disagreement_gain": "[0, 100]",
    "dr.yaw_rate_timeout_s": "(0, 3600]",
    "dr.history_s": "(0, 3600]",
    "dr.wheel_latency_s": "[-1, 1]",
    "dr.yaw_rate_latency_s": "[-1, 1]",
    "dr.imu_latency_s": "[-1, 1]",
    "gnss.std_single_m": "(0, 10000]",
    "gnss.std_dgnss_m": "(0, 10000]",
    "gnss.std_float_m": "(0, 10000]",
    "gnss.std_fixed_m": "(0, 10000]",
    "gnss.min_std_m": "(0, 10000]",
    "gnss.latency_s": "[-1, 1]",
    "gnss.lever_arm_x_m": "[-20, 20]",
    "gnss.lever_arm_y_m": "[-5, 5]",
    "gnss.position_fixes": "fix codes in [0, 8]",
    "gnss.heading_fixes": "fix codes in [0, 8]",
    "gnss.timeout_s": "(0, 3600]",
    "gnss.max_epoch_gap_s": "(0, 3600]",
    "validation.fit_points": "odd in [3, 99]",
    "validation.min_speed_mps": "(0, 100]",
    "validation.min_baseline_m": "(0, 10000]",
    "validation.max_heading_noise_deg": "(0, 360]",
    "validation.lookback_s": "(0, 3600]",
    "validation.max_error_m": "(0, 10000]",
    "validation.error_per_m": "(0, 10000]",
    "validation.consecutive_epochs": "[1, 1000]",
    "validation.std_factor": "[0, 100]",
    "validation.max_heading_std_deg": "(0, 360]",
    "validation.max_fit_s": "(0, 3600]",
    "validation.max_fit_points": "[3, 1000]",
    "validation.replay_fused_heading": "true | false",
    "validation.ring_epochs": "[4, 100000]",
    "drift.enabled": "true | false",
    "drift.window_s": "(0, 3600]",
    "drift.baseline_s": "(0, 3600]",
    "drift.min_distance_m": "(0, 10000]",
    "drift.step_init_dps": "(0, 360]",
    "drift.step_min_dps": "(0, 360]",
    "drift.step_max_dps": "(0, 360]",
    "drift.max_offset_dps": "(0, 30]",
    "drift.settled_flips": "[1, 1000]",
    "drift.standstill_tau_s": "(0, 3600]",
    "mount.enabled": "true | false",
    "mount.window_m": "(0, 10000]",
    "mount.fixes": "fix codes in [0, 8]",
    "mount.step_init_deg": "(0, 360]",
    "mount.step_min_deg": "(0, 360]",
    "mount.step_max_deg": "(0, 360]",
    "mount.max_deg": "(0, 45]",
    "mount.settled_flips": "[1, 1000]",
    "scale.enabled": "true | false",
    "scale.window_m": "(0, 10000]",
    "scale.min_chord_frac": "(0, 1]",
    "scale.step_init_frac": "(0, 1]",
    "scale.step_min_frac": "(0, 1]",
    "scale.step_max_frac": "(0, 1]",
    "scale.max_error_frac": "(0, 0.5]",
    "scale.settled_flips": "[1, 1000]",
    "latency.enabled": "true | false",
    "latency.min_accel_mps2": "(0, 100]",
    "latency.speed_window_s": "(0, 3600]",
    "latency.step_init_s": "(0, 3600]",
    "latency.step_min_s": "(0, 3600]",
    "latency.step_max_s": "(0, 3600]",
    "latency.max_abs_s": "(0, 2]",
    "fusion.method": "ekf | paper | graph",
    "fusion.heading_time_const_s": "(0, 3600]",
    "fusion.heading_dist_const_m": "(0, 10000]",
    "fusion.heading_min_ratio": "[0, 1]",
    "fusion.heading_max_ratio": "(0, 1]",
    "fusion.heading_consistency_deg": "(0, 360]",
    "fusion.heading_consistent_epochs": "[1, 1000]",
    "fusion.blend_time_s": "(0, 3600]",
    "fusion.min_correction_mps": "(0, 100]",
    "fusion.max_correction_mps": "(0, 100]",
    "fusion.converged_m": "(0, 10000]",
    "fusion.gate_sigma": "(0, 100]",
    "fusion.gate_margin_m": "(0, 10000]",
    "fusion.latch_sigma": "(0, 100]",
    "fusion.latch_small_m": "(0, 10000]",
    "fusion.latch_confirm_s": "(0, 3600]",
    "fusion.gate_reset_s": "(0, 3600]",
    "ekf.pos_noise_m2_per_m": "(0, 10000]",
    "ekf.yaw_noise_dps": "(0, 360]",
    "ekf.offset_walk_dps": "(0, 360]",
    "ekf.scale_walk_frac": "(0, 1]",
    "ekf.latency_walk_s": "(0, 3600]",
    "ekf.initial_offset_std_dps": "(0, 360]",
    "ekf.initial_scale_std_frac": "(0, 1]",
    "ekf.initial_latency_std_s": "(0, 3600]",
    "ekf.calibrated_offset_std_dps": "(0, 360]",
    "ekf.calibrated_scale_std_frac": "(0, 1]",
    "ekf.calibrated_latency_std_s": "(0, 3600]",
    "ekf.standstill_offset_std_dps": "(0, 360]",
    "ekf.gate_chi2": "(0, 1e6]",
    "ekf.latch_chi2": "(0, 1e6]",
    "ekf.latch_max_multipath_m": "[0, 1e6]",
    "ekf.corr_time_fixed_s": "[0, 3600]",
    "ekf.corr_time_float_s": "(0, 3600]",
    "ekf.corr_time_other_s": "(0, 3600]",
    "ekf.corr_share": "[0, 0.99]",
    "ekf.adapt_epochs": "[1, 100000]",
    "ekf.max_inflation": "[1, 1e6]",
    "ekf.min_inflation_default_std": "[0.01, 1]",
    "ekf.reanchor_s": "(0, 3600]",
    "error.distance_error_frac": "(0, 1]",
    "error.calibrated_distance_error_frac": "(0, 1]",
    "error.heading_drift_dps": "(0, 360]",
    "error.initial_heading_std_deg": "(0, 360]",
    "error.min_heading_std_deg": "(0, 360]",
    "error.heading_epochs": "[1, 10000]",
    "error.stale_yaw_heading_dps": "(0, 360]",
    "standstill.speed_mps": "(0, 100]",
    "standstill.min_duration_s": "(0, 3600]",
    "standstill.max_gyro_dps": "(0, 360]",
    "monitor.max_abs_time_s": "(0, 1e12]",
    "monitor.time_outlier_s": "(0, 3600]",
    "monitor.time_jump_s": "(0, 3600]",
    "monitor.flag_hold_s": "(0, 3600]",
    "monitor.max_speed_mps": "(0, 200]",
    "monitor.max_yaw_rate_dps": "(0, 1000]",
    "monitor.max_yaw_accel_dps2": "(0, 100000]",
    "monitor.yaw_step_allowance_dps": "(0, 360]",
    "monitor.yaw_stuck_s": "(0, 3600]",
    "monitor.yaw_stuck_min_dps": "(0, 360]",
    "monitor.alt_yaw_tau_s": "(0, 3600]",
    "monitor.alt_learn_tau_s": "(0, 3600]",
    "monitor.alt_learn_min_s": "(0, 3600]",
    "monitor.alt_min_speed_mps": "(0, 100]",
    "monitor.substitute_heading_dps": "(0, 360]",
    "monitor.wheel_timeout_s": "(0, 3600]",
    "monitor.bridge_rate_hz": "(0, 10000]",
    "monitor.max_decel_mps2": "(0, 100]",
    "monitor.dropout_release_mps": "(0, 100]",
    "monitor.max_bridge_s": "(0, 3600]",
    "monitor.bridge_accel_mps2": "(0, 100]",
    "monitor.glitch_abs_mps": "(0, 100]",
    "monitor.glitch_frac": "(0, 1]",
    "monitor.imu_acc_rail_mps2": "(0, 1000]",
    "monitor.imu_gyro_rail_dps": "(0, 10000]",
    "monitor.imu_saturation_hold_s": "(0, 3600]",
    "monitor.imu_timeout_s": "(0, 3600]",
    "monitor.gnss_frozen_speed_mps": "(0, 100]",
    "monitor.max_plane_coord_m": "(0, 1e8]",
    "monitor.clock_window_s": "(0, 3600]",
    "monitor.clock_tau_s": "(0, 3600]",
    "monitor.clock_min_pairs": "[1, 100000]",
    "monitor.clock_min_info_mps2": "(0, 100]",
    "monitor.clock_max_residual_mps": "(0, 100]",
    "monitor.max_clock_offset_s": "(0, 3600]",
    "projection.crs": "tm | utm | a projected CRS pyproj knows",
}

# (smaller, larger): the value of the first key must not exceed the second's.
ORDER: tuple[tuple[str, str], ...] = (
    ("validation.fit_points", "validation.max_fit_points"),
    ("drift.step_min_dps", "drift.step_init_dps"),
    ("drift.step_init_dps", "drift.step_max_dps"),
    ("drift.step_max_dps", "drift.max_offset_dps"),
    ("drift.window_s", "drift.baseline_s"),
    ("mount.step_min_deg", "mount.step_init_deg"),
    ("mount.step_init_deg", "mount.step_max_deg"),
    ("mount.step_max_deg", "mount.max_deg"),
    ("scale.step_min_frac", "scale.step_init_frac"),
    ("scale.step_init_frac", "scale.step_max_frac"),
    ("scale.step_max_frac", "scale.max_error_frac"),
    ("latency.step_min_s", "latency.step_init_s"),
    ("latency.step_init_s", "latency.step_max_s"),
    ("latency.step_max_s", "latency.max_abs_s"),
    ("fusion.heading_min_ratio", "fusion.heading_max_ratio"),
    ("fusion.min_correction_mps", "fusion.max_correction_mps"),
    ("error.calibrated_distance_error_frac", "error.distance_error_frac"),
)

_INTERVAL = re.compile(r"^\s*([\[(])\s*([-+0-9.eE]+|-inf)\s*,\s*([-+0-9.eE]+|inf)\s*([\])])\s*$")
_CODES = re.compile(r"^fix codes in (\[.*\])$")
_ODD = re.compile(r"^odd in (\[.*\])$")
FREE_TEXT = "tm | utm | a projected CRS pyproj knows"


@dataclass(frozen=True)
class Interval:
    lo: float
    hi: float
    lo_closed: bool
    hi_closed: bool

    def contains(self, x: float) -> bool:
        above = x >= self.lo if self.lo_closed else x > self.lo
        below = x <= self.hi if self.hi_closed else x < self.hi
        return above and below


@functools.lru_cache(maxsize=None)
def parse_interval(text: str) -> Interval | None:
    m = _INTERVAL.match(text)
    if not m:
        return None
    return Interval(float(m.group(2)), float(m.group(3)), m.group(1) == "[", m.group(4) == "]")


def range_error(key: str, value: Any, text: str | None = None) -> str | None:
    """Why ``value`` is outside the range of ``key`` (None: inside, or no range known)."""
    text = RANGES.get(key) if text is None else text
    if text is None or text == FREE_TEXT:
        return None
    if text == "true | false":
        return None if isinstance(value, bool) else f"{key} = {value!r} is not true or false"
    m = _CODES.match(text)
    if m:
        iv = parse_interval(m.group(1))
        bad = [c for c in value if not (isinstance(c, int) and iv is not None and iv.contains(c))]
        return f"{key} = {list(value)!r}: {bad} not {text.removeprefix('fix codes ')} (valid: {text})" if bad else None
    m = _ODD.match(text)
    if m:
        problem = range_error(key, value, m.group(1))
        if problem:
            return f"{problem} (valid: {text})"
        return None if float(value) % 2 == 1 else f"{key} = {value!r} is not odd (valid: {text}; the tangent is taken at the middle fix)"
    iv = parse_interval(text)
    if iv is None:  # word choices
        choices = [c.strip() for c in text.split("|")]
        return None if value in choices else f"{key} = {value!r} is not one of {text}"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)) and not iv.contains(float(value)):
        return f"{key} = {value!r} is not a number in {text}"
    if not iv.contains(float(value)):
        return f"{key} = {value!r} is outside its valid range {text}"
    return None



def order_errors(values: dict[str, Any]) -> list[str]:
    """Every ``ORDER`` pair out of order in ``{dotted key: value}`` (pairs with a key missing are skipped)."""
    out = []
    for small, large in ORDER:
        if small in values and large in values and values[small] > values[large]:
            out.append(f"{small} = {values[small]!r} is above {large} = {values[large]!r} "
                       f"(need {small.split('.', 1)[1]} <= {large.split('.', 1)[1]})")
    return out

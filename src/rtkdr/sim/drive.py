"""Assemble one simulated drive: route -> motion -> truth -> sensors -> tables (in memory)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from rtkdr.sim.geodesy import LocalGrid
from rtkdr.sim.gnss import SOLUTIONS, GnssTruth, simulate_gnss
from rtkdr.sim.lanes import lane_ids_at, lane_map
from rtkdr.sim.params import ParamError, SimParams, apply_overrides, resolve_drawn, to_dict
from rtkdr.sim.profile import Limits, Motion
from rtkdr.sim.profiles import DEFAULT_GNSS_PROFILE, DEFAULT_VEHICLE_PROFILE, GnssProfile, VehicleProfile, gnss_profile, vehicle_profile
from rtkdr.sim.scenarios import PRESETS, SUITE, SUITE_DESCRIPTION, Route, preset_params
from rtkdr.sim.sensors import (
    Table,
    draw_imu_bias,
    draw_wheel_scales,
    draw_yaw_offset,
    reverse_flag,
    sample_times,
    simulate_imu,
    simulate_wheels,
    simulate_yaw_rate,
)
from rtkdr.sim.trajectory import Leg, leg_time_span, plan_motion, time_at_s, truth_at

MAX_SENSOR_RATE_HZ = 1000.0
ZONE_LABELS = {"open": "open", "urban": "urban", "tunnel": "tunnel"}  # zone kind -> segments.csv label
TRUTH_CONVENTIONS = {
    "time": "a sample stamped t_s describes the car at true time t_s - latency_s of its sensor",
    "wheel_scale_factor": "measured wheel speed = true * scale_factor (+ noise, quantisation)",
    "yaw_offset": "measured yaw rate = true body z rate + offset(t) (+ noise); offset linear between knots, knots at true time",
    "mount_pitch_deg": "IMU pitched nose-up by this angle relative to the body; at rest on level ground atan2(acc_x, acc_z) = it",
    "imu_bias": "added to each IMU column, in the column's unit",
    "heading_deg": "reference heading: true compass heading of the vehicle nose (clockwise from true north)",
}


@dataclass(frozen=True)
class SimDrive:
    """One simulated drive, in memory.

    ``tables``: file name -> :class:`~rtkdr.sim.sensors.Table` (gnss.csv,
    wheels.csv, yaw_rate.csv, imu.csv unless the car has no IMU,
    reference.csv, segments.csv);
    ``drive_toml``, ``truth_sensors`` and ``lanes`` are the JSON/TOML-able
    contents of drive.toml, truth_sensors.json and lanes.geojson. ``params``
    are the parameters actually used (draws resolved). ``legs`` and
    ``motion`` give the exact truth at any time (:meth:`truth_at`).
    Treat every container as read-only.
    """

    scenario: str
    seed: int
    description: str
    params: SimParams
    tables: dict[str, Table]
    drive_toml: dict
    truth_sensors: dict
    lanes: dict
    legs: tuple[Leg, ...]
    motion: Motion
    grid: LocalGrid
    gnss_profile: GnssProfile
    vehicle_profile: VehicleProfile

    @property
    def duration_s(self) -> float:
        return self.motion.t_end_s

    def truth_at(self, t_s: np.ndarray):
        """Exact truth (:class:`~rtkdr.sim.trajectory.Truth`) at absolute times ``t_s`` (true time)."""
        return truth_at(list(self.legs), self.motion, np.asarray(t_s, dtype=float) - self.params.start_unix_s)


def list_scenarios() -> dict[str, str]:
    """Preset name -> one-line description (``suite`` last)."""
    out = {name: p.description for name, p in PRESETS.items()}
    out[SUITE] = SUITE_DESCRIPTION
    return out


def _validate(p: SimParams) -> None:
    for key, rate in (("wheels.rate_hz", p.wheels.rate_hz), ("yaw.rate_hz", p.yaw.rate_hz), ("imu.rate_hz", p.imu.rate_hz),
                      ("gnss.rate_hz", p.gnss.rate_hz), ("reference_rate_hz", p.reference_rate_hz)):
        if not 0 < rate <= MAX_SENSOR_RATE_HZ:
            raise ParamError(f"{key} must be in (0, {MAX_SENSOR_RATE_HZ:g}] Hz, got {rate}")
    if p.gnss.solution not in SOLUTIONS:
        raise ParamError(f"gnss.solution must be one of {', '.join(SOLUTIONS)}, got {p.gnss.solution!r}")
    if p.wheels.form not in ("four", "speed", "ticks"):
        raise ParamError(f"wheels.form must be 'four', 'speed' or 'ticks', got {p.wheels.form!r}")
    for key, value in (("profile.accel_mps2", p.profile.accel_mps2), ("profile.decel_mps2", p.profile.decel_mps2),
                       ("profile.jerk_mps3", p.profile.jerk_mps3), ("profile.lateral_accel_mps2", p.profile.lateral_accel_mps2),
                       ("yaw.drift_knot_s", p.yaw.drift_knot_s), ("lane_width_m", p.lane_width_m)):
        if not value > 0:
            raise ParamError(f"{key} must be positive, got {value}")
    for key, value in (("wheels.latency_s", p.wheels.latency_s), ("yaw.latency_s", p.yaw.latency_s),
                       ("imu.latency_s", p.imu.latency_s), ("gnss.latency_s", p.gnss.latency_s)):
        if not math.isfinite(value):
            raise ParamError(f"{key} must be a finite number, got {value}")


def simulate(scenario: str, seed: int = 0, overrides: dict[str, object] | None = None,
             gnss_profile: str = DEFAULT_GNSS_PROFILE, vehicle_profile: str = DEFAULT_VEHICLE_PROFILE) -> SimDrive:
    """Simulate preset ``scenario`` with ``seed``; ``overrides`` maps dotted keys to values.

    ``gnss_profile`` / ``vehicle_profile`` name a receiver and a car
    (:mod:`rtkdr.sim.profiles`); their settings sit between the preset's
    defaults and ``overrides``. Raises :class:`~rtkdr.sim.params.ParamError`
    for an unknown scenario or profile or a bad override (the message names it).
    """
    if scenario not in PRESETS:
        raise ParamError(f"unknown scenario '{scenario}' (known: {', '.join(PRESETS)})")
    gp, vp = _gnss_profile(gnss_profile), _vehicle_profile(vehicle_profile)
    params = apply_overrides(apply_overrides(apply_overrides(preset_params(scenario), gp.overrides), vp.overrides), overrides)
    params = resolve_drawn(params, seed)
    _validate(params)
    preset = PRESETS[scenario]
    try:
        route: Route = preset.build(params.route, params)
    except ValueError as exc:  # geometry that cannot be built from the given route.* values
        raise ParamError(f"scenario '{scenario}': {exc}") from exc
    legs = list(route.legs)
    pr = params.profile
    motion = plan_motion(legs, Limits(pr.accel_mps2, pr.decel_mps2, pr.jerk_mps3), pr.lateral_accel_mps2,
                         pr.min_curve_speed_mps, params.lead_in_s)
    grid = LocalGrid(params.origin_lat_deg, params.origin_lon_deg)

    reverse_spans = _reverse_spans(legs, motion)
    scales = draw_wheel_scales(params, seed)
    knots = draw_yaw_offset(params, seed, motion.t_end_s + max(0.0, -params.yaw.latency_s))
    bias = draw_imu_bias(params, seed)
    gnss_table, gnss_truth = simulate_gnss(params, seed, legs, motion, grid, route.scripted_bursts)
    reference, lane_spans = _reference(params, legs, motion, grid, reverse_spans)
    tables = {
        "gnss.csv": gnss_table,
        "wheels.csv": simulate_wheels(params, seed, legs, motion, scales, reverse_spans),
        "yaw_rate.csv": simulate_yaw_rate(params, seed, legs, motion, knots),
        "imu.csv": simulate_imu(params, seed, legs, motion, bias),
        "reference.csv": reference,
        "segments.csv": _segments(params, legs, motion, gnss_truth, reverse_spans),
    }
    if not params.imu.present:  # simulated all the same (its streams are its own), just not written
        del tables["imu.csv"]
    truth = _truth_sensors(scenario, seed, params, grid, scales, knots, bias, gnss_truth, lane_spans, motion)
    truth["profiles"] = _profiles_record(gp, vp)
    return SimDrive(
        scenario=scenario,
        seed=seed,
        description=preset.description,
        params=params,
        tables=tables,
        drive_toml=_drive_toml(scenario, seed, params, preset.description, gp, vp),
        truth_sensors=truth,
        lanes=lane_map(legs, grid, params.lane_width_m),
        legs=tuple(legs),
        motion=motion,
        grid=grid,
        gnss_profile=gp,
        vehicle_profile=vp,
    )


# the function arguments shadow the module-level resolvers inside simulate()
_gnss_profile, _vehicle_profile = gnss_profile, vehicle_profile


def _profiles_record(gp: GnssProfile, vp: VehicleProfile) -> dict:
    return {"gnss": {"name": gp.name, "description": gp.description, "sets": gp.overrides},
            "vehicle": {"name": vp.name, "description": vp.description, "sets": vp.overrides}}


def _reverse_spans(legs: list[Leg], motion: Motion) -> list[tuple[float, float]]:
    """Relative times in reverse gear: a reverse leg from its start until it arrives (then parked)."""
    spans = []
    for k, leg in enumerate(legs):
        if leg.direction < 0:
            spans.append((leg_time_span(motion, k)[0], time_at_s(legs, motion, k, leg.path.length_m)))
    return spans


def _reference(p: SimParams, legs: list[Leg], motion: Motion, grid: LocalGrid, reverse_spans) -> tuple[Table, list]:
    t = sample_times(motion.t_end_s, p.reference_rate_hz)
    tr = truth_at(legs, motion, t)
    lat, lon = grid.to_latlon(tr.east_m, tr.north_m)
    lanes = lane_ids_at(legs, tr.leg, tr.s_m)
    cols = {
        "t_s": p.start_unix_s + t,
        "lat_deg": lat,
        "lon_deg": lon,
        "height_m": tr.up_m,
        "heading_deg": grid.compass_deg(tr.yaw_rad, lat, lon),
        "speed_mps": tr.speed_mps,
        "reverse": reverse_flag(t, reverse_spans),
        "slope_deg": np.degrees(tr.pitch_rad),
        "yaw_rate_dps": np.degrees(tr.yaw_rate_rps),
        "lane_id": lanes,
    }
    fmts = {"t_s": "%.6f", "lat_deg": "%.10f", "lon_deg": "%.10f", "height_m": "%.4f", "heading_deg": "%.6f",
            "speed_mps": "%.6f", "reverse": "%d", "slope_deg": "%.6f", "yaw_rate_dps": "%.6f", "lane_id": "%s"}
    # lane spans (absolute t_s) for truth_sensors.json
    spans: list[list] = []
    for ti, lane in zip(cols["t_s"], lanes, strict=True):
        if spans and spans[-1][2] == lane:
            spans[-1][1] = float(ti)
        else:
            spans.append([float(ti), float(ti), lane])
    return Table("reference.csv", cols, fmts, comment="truth for evaluation only"), spans


def _segments(p: SimParams, legs: list[Leg], motion: Motion, gt: GnssTruth, reverse_spans) -> Table:
    rows: list[tuple[float, float, str]] = []
    for t0, t1, kind in gt.zone_intervals:
        if kind in ZONE_LABELS:
            rows.append((t0, t1, ZONE_LABELS[kind]))
    for k, leg in enumerate(legs):
        t_leg0, t_leg1 = leg_time_span(motion, k)
        for road in leg.roads:
            t0 = t_leg0 if road.s0_m <= 0 else time_at_s(legs, motion, k, road.s0_m)
            t1 = t_leg1 if road.s1_m >= leg.path.length_m else time_at_s(legs, motion, k, road.s1_m)
            rows.extend((t0, t1, label) for label in road.labels if label not in ZONE_LABELS.values())
    rows.extend((a, b, "outage") for a, b in gt.outages)
    rows.extend((b.t_start_s, b.t_end_s, "multipath") for b in gt.bursts)
    rows.extend((a, b, "standstill") for a, b in motion.standstill_intervals())
    rows.extend((a, b, "reverse") for a, b in reverse_spans)
    rows = _merge_labels(rows)
    end = motion.t_end_s
    rows = [(max(0.0, a), min(end, b), lab) for a, b, lab in rows if min(end, b) > max(0.0, a)]
    rows.sort(key=lambda r: (r[0], r[2]))
    return Table(
        "segments.csv",
        {"t_start_s": np.array([p.start_unix_s + r[0] for r in rows]), "t_end_s": np.array([p.start_unix_s + r[1] for r in rows]),
         "label": np.array([r[2] for r in rows], dtype=object)},
        {"t_start_s": "%.6f", "t_end_s": "%.6f", "label": "%s"},
    )


def _merge_labels(rows: list[tuple[float, float, str]]) -> list[tuple[float, float, str]]:
    """Join touching/overlapping intervals of the same label."""
    out: list[tuple[float, float, str]] = []
    for label in sorted({r[2] for r in rows}):
        spans = sorted((a, b) for a, b, lab in rows if lab == label)
        merged: list[list[float]] = []
        for a, b in spans:
            if merged and a <= merged[-1][1] + 1e-9:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        out.extend((a, b, label) for a, b in merged)
    return out


def _drive_toml(scenario: str, seed: int, p: SimParams, description: str, gp: GnssProfile, vp: VehicleProfile) -> dict:
    # The CAN/IMU stamping latencies are part of the vehicle's integration spec (known to whoever wires the
    # car), so the folder declares them, as a real drive.toml would; rtkdr reads them as dr.*_latency_s.
    vehicle: dict[str, object] = {
        "track_width_m": p.vehicle.track_width_m, "wheelbase_m": p.vehicle.wheelbase_m,
        "wheel_latency_s": p.wheels.latency_s, "yaw_rate_latency_s": p.yaw.latency_s, "imu_latency_s": p.imu.latency_s,
    }
    if p.wheels.form == "ticks":
        vehicle.update(ticks_per_rev=p.vehicle.ticks_per_rev, wheel_circumference_m=p.vehicle.wheel_circumference_m,
                       ticks_wrap=2 ** p.vehicle.tick_counter_bits)
    return {
        "name": f"sim-{scenario}-seed{seed}",
        "description": f"Simulated by rtkdr.sim: {description}",
        "vehicle": vehicle,
        "gnss": {"has_std": p.gnss.has_std, "rate_hz": p.gnss.rate_hz},
        "sim": {"scenario": scenario, "seed": seed, "truth": "truth_sensors.json", "lanes": "lanes.geojson",
                "gnss_profile": gp.name, "vehicle_profile": vp.name},
    }


def _truth_sensors(scenario, seed, p: SimParams, grid: LocalGrid, scales, knots, bias, gt: GnssTruth, lane_spans, motion) -> dict:
    knot_t, knot_dps = knots
    end = motion.t_end_s
    offset_end = float(np.interp(end, knot_t, knot_dps))
    keep = knot_t <= end + p.yaw.drift_knot_s  # one knot past the end so interpolation covers it
    t0 = p.start_unix_s
    return {
        "scenario": scenario,
        "seed": seed,
        "conventions": TRUTH_CONVENTIONS,
        "grid": {"proj4": grid.proj4, "origin_lat_deg": grid.lat0_deg, "origin_lon_deg": grid.lon0_deg},
        "start_unix_s": t0,
        "duration_s": end,
        "wheels": {
            "form": p.wheels.form,
            "rate_hz": p.wheels.rate_hz,
            "latency_s": p.wheels.latency_s,
            "scale_error_common": p.wheels.scale_error,
            "scale_factor_common": 1.0 + p.wheels.scale_error,
            "scale_factor": scales,
            "noise_mps": p.wheels.noise_mps,
            "quantum_mps": p.wheels.quantum_mps,
        },
        "yaw_rate": {
            "rate_hz": p.yaw.rate_hz,
            "latency_s": p.yaw.latency_s,
            "offset_start_dps": float(knot_dps[0]),
            "offset_end_dps": offset_end,
            "drift_rw_dps_per_sqrt_s": p.yaw.drift_rw_dps_per_sqrt_s,
            "offset_knots_t_s": (t0 + knot_t[keep]).tolist(),
            "offset_knots_dps": knot_dps[keep].tolist(),
            "noise_dps": p.yaw.noise_dps,
            "quantum_dps": p.yaw.quantum_dps,
            "saturation_dps": p.yaw.saturation_dps,
        },
        "imu": {
            "present": p.imu.present,
            "rate_hz": p.imu.rate_hz,
            "latency_s": p.imu.latency_s,
            "mount_pitch_deg": p.imu.mount_pitch_deg,
            "bias": bias,
            "acc_noise_mps2": p.imu.acc_noise_mps2,
            "gyro_noise_dps": p.imu.gyro_noise_dps,
            "vibration_mps2": p.imu.vibration_mps2,
        },
        "gnss": {
            "solution": p.gnss.solution,
            "has_std": p.gnss.has_std,
            "rate_hz": p.gnss.rate_hz,
            "latency_s": p.gnss.latency_s,
            "error_std_m": {"rtk_fixed": p.gnss.fixed_std_m, "rtk_float": p.gnss.float_std_m, "single": p.gnss.single_std_m,
                            "dgps": p.gnss.dgps_std_m},
            "error_tau_s": {"rtk_fixed": p.gnss.fixed_tau_s, "rtk_float": p.gnss.float_tau_s, "single": p.gnss.single_tau_s,
                            "dgps": p.gnss.dgps_tau_s},
            "urban_error_factor": p.gnss.urban_error_factor,
            "side_bias_std_m": {"open": p.gnss.side_bias_open_m, "urban": p.gnss.side_bias_urban_m},
            "side_bias_tau_s": p.gnss.side_bias_tau_s,
            "outages": [[t0 + a, t0 + b] for a, b in gt.outages],
            "multipath_bursts": [
                {"t_start_s": t0 + b.t_start_s, "t_end_s": t0 + b.t_end_s, "peak_m": b.peak_m, "bias_east_m": b.east_m,
                 "bias_north_m": b.north_m, "bias_up_m": b.up_m, "claims_fixed": b.fooled}
                for b in gt.bursts
            ],
        },
        "lanes": {"lane_width_m": p.lane_width_m, "lane_id_spans": lane_spans},
        "params": to_dict(replace(p)),
    }

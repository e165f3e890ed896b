"""Simulator parameters: frozen dataclasses, SI units in every field name.

Every number the simulator uses lives here (or in a preset's route
dataclass, :mod:`rtkdr.sim.scenarios`), so that ``--set group.field=value``
can change any of it and ``truth_sensors.json`` can record all of it.

Injected sensor errors that default to ``nan`` are *drawn per seed* from the
documented ``*_min`` / ``*_max`` range (magnitude uniform in the range, sign
random where the field says so). Setting the field to a number fixes it.
:func:`resolve_drawn` replaces every ``nan`` by its drawn value, so the
parameters written to ``truth_sensors.json`` reproduce the drive exactly.

Angles are given in degrees in fields named ``*_deg`` / ``*_dps`` because
that is how people think about them; they are converted to radians where
they are used.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
import zlib
from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import Any

import numpy as np

from rtkdr.core.units import MPS_TO_KMH

NAN = math.nan
KPH_PER_MPS = MPS_TO_KMH  # rtkdr.core.units


@dataclass(frozen=True)
class VehicleParams:
    """Vehicle geometry. The reference point is the rear-axle centre."""

    track_width_m: float = 1.60  # rear (and front) track: lateral distance between wheel centres
    wheelbase_m: float = 2.70  # rear axle to front axle
    wheel_circumference_m: float = 2.05  # nominal rolling circumference (what the CAN scaling assumes)
    ticks_per_rev: int = 96  # wheel-pulse teeth per revolution
    tick_counter_bits: int = 16  # counters wrap at 2**bits


@dataclass(frozen=True)
class ProfileParams:
    """Driver model: limits of the speed profile (see :mod:`rtkdr.sim.profile`)."""

    accel_mps2: float = 1.5  # longitudinal acceleration limit
    decel_mps2: float = 2.0  # longitudinal deceleration limit (positive number)
    jerk_mps3: float = 1.0  # |d(accel)/dt| limit
    lateral_accel_mps2: float = 2.0  # speed in a curve is capped at sqrt(a_lat / |curvature|)
    min_curve_speed_mps: float = 1.5  # never plan slower than this in a curve (parking arcs)


@dataclass(frozen=True)
class WheelParams:
    """CAN wheel-speed (or wheel-pulse) sensors."""

    form: str = "four"  # "four": fl/fr/rl/rr speeds; "speed": one vehicle speed; "ticks": four pulse counters
    rate_hz: float = 50.0
    latency_s: float = 0.01  # stamp = true time + latency
    scale_error: float = NAN  # common tyre scale error: measured = true * (1 + scale_error); nan = draw
    scale_error_min: float = 0.010  # draw range of scale_error (always positive: worn/hot tyres read high)
    scale_error_max: float = 0.025
    scale_spread: float = 0.001  # 1-sigma per-wheel deviation around the common scale error
    noise_mps: float = 0.02  # white noise per wheel-speed sample
    quantum_mps: float = 0.01 / KPH_PER_MPS  # CAN resolution (Toyota: 0.01 km/h); 0 = none
    signed: bool = False  # False: magnitudes + reverse flag (like CAN); True: negative in reverse


@dataclass(frozen=True)
class YawRateParams:
    """ESC yaw-rate sensor: measures the body z rate, positive turning left."""

    rate_hz: float = 50.0
    latency_s: float = 0.01
    offset_dps: float = NAN  # offset at the start of the drive; nan = draw (random sign)
    offset_min_dps: float = 0.1
    offset_max_dps: float = 0.5
    drift_rw_dps_per_sqrt_s: float = 0.002  # random-walk intensity of the offset drift
    drift_knot_s: float = 1.0  # the random walk is drawn at these knots and linearly interpolated
    noise_dps: float = 0.05  # white noise per sample
    quantum_dps: float = 0.01  # 0 = none
    saturation_dps: float = 100.0  # |output| clipped here


@dataclass(frozen=True)
class ImuParams:
    """Small IMU mounted with an unknown pitch angle; at the reference point."""

    present: bool = True  # False: the car has no IMU (no imu.csv is written)
    rate_hz: float = 100.0
    latency_s: float = 0.005
    all_axes: bool = False  # False: the paper's acc_x, acc_z, gyro_y only
    mount_pitch_deg: float = NAN  # IMU pitched NOSE-UP by this angle relative to the body; nan = draw
    mount_pitch_min_deg: float = 1.0  # draw range of |mount_pitch_deg| (sign random)
    mount_pitch_max_deg: float = 3.0
    acc_bias_max_mps2: float = 0.01  # each accelerometer bias drawn uniform in +/- this
    gyro_bias_max_dps: float = 0.05  # each gyro bias drawn uniform in +/- this
    acc_noise_mps2: float = 0.02  # white noise per sample
    gyro_noise_dps: float = 0.05
    vibration_mps2: float = 0.05  # 1-sigma of the narrow-band vibration at full amplitude
    vibration_hz: float = 12.0  # centre frequency of the vibration (wheel hop / body modes)
    vibration_full_speed_mps: float = 10.0  # vibration amplitude grows linearly up to this speed


@dataclass(frozen=True)
class GnssParams:
    """Low-cost GNSS receiver model (see :mod:`rtkdr.sim.gnss`); the defaults are an RTK receiver."""

    rate_hz: float = 5.0
    latency_s: float = 0.0  # the receiver stamps its solutions with GNSS time
    has_std: bool = True  # write h_std_m / std_north_m / std_east_m
    # What the receiver can compute at best: "rtk" (fixed/float/single), "dgps" (DGPS/SBAS or single, no
    # corrections for RTK) or "single" (single point only). The fix-type chain runs as for "rtk" and its
    # states are mapped down (fixed, float -> DGPS for "dgps"; everything -> single for "single").
    solution: str = "rtk"
    # Gauss-Markov position error per horizontal axis, by fix type
    fixed_std_m: float = 0.015
    fixed_tau_s: float = 30.0
    float_std_m: float = 0.25
    float_tau_s: float = 20.0
    single_std_m: float = 1.5
    single_tau_s: float = 60.0
    dgps_std_m: float = 0.8  # DGPS/SBAS solution (fix 2)
    dgps_tau_s: float = 60.0
    urban_error_factor: float = 1.0  # in urban zones the error std of every fix type is this times larger
    # Sideways bias: a Gauss-Markov process ACROSS the road (left positive), the signature of a street
    # canyon (the satellites on one side are blocked or reflected), so the error sits on one side for tens of s
    side_bias_open_m: float = 0.0  # its std in open sky
    side_bias_urban_m: float = 0.0  # its std in urban zones
    side_bias_tau_s: float = 40.0
    up_std_factor: float = 1.8  # vertical error std = factor * horizontal per-axis std
    report_jitter: float = 0.2  # reported std = true std * lognormal(0, jitter), slowly varying
    report_std_factor: float = 1.0  # reported std = nominal std of the reported type * this (* jitter)
    urban_report_std_factor: float = 1.0  # and * this in urban zones (< urban_error_factor: it under-reports)
    std_from_hdop_m: float = 0.0  # > 0: reported h_std_m = hdop * this (receivers without GST), no jitter
    sats_tau_s: float = 0.0  # > 0: num_sv (and so hdop) varies as a Gauss-Markov process of this time constant; 0 = per epoch
    speed_noise_mps: float = 0.05  # Doppler speed noise
    # fix-type Markov chain in urban zones: mean dwell per state
    urban_fixed_dwell_s: float = 25.0
    urban_float_dwell_s: float = 12.0
    urban_single_dwell_s: float = 8.0
    # short float dips in open sky
    open_float_rate_per_min: float = 0.2
    open_float_min_s: float = 2.0
    open_float_max_s: float = 6.0
    # multipath bursts in urban zones (Poisson in time)
    multipath_rate_per_min: float = 2.5
    multipath_open_rate_per_min: float = 0.0  # bursts in open sky too (trucks, sound walls, overpass piers)
    multipath_min_s: float = 6.0  # whole burst duration, ramps included
    multipath_max_s: float = 20.0
    multipath_ramp_s: float = 2.5  # error ramps in and out over this time
    multipath_peak_min_m: float = 2.0
    multipath_peak_max_m: float = 9.0
    multipath_fooled_prob: float = 0.5  # chance the receiver still claims RTK fixed with a small std
    multipath_fooled_std_m: float = 0.03  # the small h_std it then reports
    # reacquisition after an outage (tunnel, underpass)
    reacquire_first_fix_s: float = 1.0  # no rows for this long after leaving the outage zone
    reacquire_single_s: float = 2.0  # then single ...
    reacquire_float_s: float = 12.0  # ... then float before RTK fixed again (long outages)
    reacquire_float_short_s: float = 3.0  # float after a short outage
    short_outage_s: float = 10.0  # outages shorter than this are "short"


@dataclass(frozen=True)
class SimParams:
    """Everything one simulated drive depends on (plus the seed and the route)."""

    origin_lat_deg: float = 37.40
    origin_lon_deg: float = 127.10
    origin_height_m: float = 60.0  # ellipsoidal-like height of the route start
    start_unix_s: float = 1_718_000_000.0  # t_s of the first sample (2024-06-10, UTC)
    lead_in_s: float = 5.0  # standstill before the car moves off (sensors settle)
    reference_rate_hz: float = 20.0
    lane_width_m: float = 3.5
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    profile: ProfileParams = field(default_factory=ProfileParams)
    wheels: WheelParams = field(default_factory=WheelParams)
    yaw: YawRateParams = field(default_factory=YawRateParams)
    imu: ImuParams = field(default_factory=ImuParams)
    gnss: GnssParams = field(default_factory=GnssParams)
    route: Any = None  # the preset's own route dataclass (rtkdr.sim.scenarios)


# Overrides that switch off every random error and every latency: the sensors
# then read the truth exactly (used by the integration tests).
NOISELESS: dict[str, object] = {
    "wheels.scale_error": 0.0,
    "wheels.scale_spread": 0.0,
    "wheels.noise_mps": 0.0,
    "wheels.quantum_mps": 0.0,
    "wheels.latency_s": 0.0,
    "yaw.offset_dps": 0.0,
    "yaw.drift_rw_dps_per_sqrt_s": 0.0,
    "yaw.noise_dps": 0.0,
    "yaw.quantum_dps": 0.0,
    "yaw.latency_s": 0.0,
    "imu.mount_pitch_deg": 0.0,
    "imu.acc_bias_max_mps2": 0.0,
    "imu.gyro_bias_max_dps": 0.0,
    "imu.acc_noise_mps2": 0.0,
    "imu.gyro_noise_dps": 0.0,
    "imu.vibration_mps2": 0.0,
    "imu.latency_s": 0.0,
}


class ParamError(ValueError):
    """A bad ``--set`` key or value (a user error: the CLI shows the message only)."""


def parse_value(text: str) -> object:
    """A ``--set`` value: a TOML literal (``5``, ``0.3``, ``true``, ``"ticks"``, ``nan``).

    A bare word that is not valid TOML (``ticks``) is taken as a string.
    """
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _coerce(key: str, value: object, kind: object) -> object:
    """Check ``value`` against the field type ``kind``; int -> float is allowed."""
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamError(f"{key} expects a number, got {value!r}")
        return float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamError(f"{key} expects an integer, got {value!r}")
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise ParamError(f"{key} expects true or false, got {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise ParamError(f"{key} expects a string, got {value!r}")
        return value
    raise ParamError(f"{key} cannot be set (it is a group, not a value)")


def _known_keys(obj: object, prefix: str = "") -> list[str]:
    out: list[str] = []
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if is_dataclass(value):
            out.extend(_known_keys(value, f"{prefix}{f.name}."))
        else:
            out.append(f"{prefix}{f.name}")
    return out


def apply_overrides(params: SimParams, overrides: dict[str, object] | None) -> SimParams:
    """Return ``params`` with each dotted ``key: value`` replaced (type-checked).

    Raises :class:`ParamError` naming the key when it is unknown or the value
    has the wrong type.
    """
    for key, value in (overrides or {}).items():
        params = _set(params, key, key.split("."), value)
    return params


def _set(obj: Any, full_key: str, parts: list[str], value: object) -> Any:
    names = {f.name: f for f in fields(obj)}
    head = parts[0]
    if head not in names:
        known = ", ".join(_known_keys(obj))
        raise ParamError(f"unknown parameter '{full_key}' (known here: {known})")
    current = getattr(obj, head)
    if len(parts) == 1:
        if is_dataclass(current):
            raise ParamError(f"'{full_key}' is a group; set one of its fields, e.g. {full_key}.{fields(current)[0].name}")
        kind = typing.get_type_hints(type(obj))[head]
        return replace(obj, **{head: _coerce(full_key, value, kind)})
    if not is_dataclass(current):
        raise ParamError(f"unknown parameter '{full_key}' ('{head}' is a value, not a group)")
    return replace(obj, **{head: _set(current, full_key, parts[1:], value)})


def to_dict(obj: object) -> dict[str, object]:
    """Nested plain dict of a params dataclass (for JSON)."""
    return dataclasses.asdict(obj)  # type: ignore[arg-type]


def rng_for(seed: int, stream: str) -> np.random.Generator:
    """An independent, reproducible generator per (seed, named stream).

    Each random part of the simulator draws from its own stream, so changing
    one parameter (say the GNSS rate) does not reshuffle the wheel errors.
    """
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(stream.encode())]))


def _draw_signed(rng: np.random.Generator, lo: float, hi: float) -> float:
    """Magnitude uniform in [lo, hi], sign random."""
    magnitude = rng.uniform(lo, hi)
    return float(magnitude if rng.random() < 0.5 else -magnitude)


def resolve_drawn(params: SimParams, seed: int) -> SimParams:
    """Replace every ``nan`` error parameter by its per-seed draw (see module doc)."""
    rng = rng_for(seed, "drawn-errors")
    # Always draw all three, in a fixed order, so one being set does not shift the others.
    scale = float(rng.uniform(params.wheels.scale_error_min, params.wheels.scale_error_max))
    offset = _draw_signed(rng, params.yaw.offset_min_dps, params.yaw.offset_max_dps)
    mount = _draw_signed(rng, params.imu.mount_pitch_min_deg, params.imu.mount_pitch_max_deg)
    wheels, yaw, imu = params.wheels, params.yaw, params.imu
    if math.isnan(wheels.scale_error):
        wheels = replace(wheels, scale_error=scale)
    if math.isnan(yaw.offset_dps):
        yaw = replace(yaw, offset_dps=offset)
    if math.isnan(imu.mount_pitch_deg):
        imu = replace(imu, mount_pitch_deg=mount)
    return replace(params, wheels=wheels, yaw=yaw, imu=imu)

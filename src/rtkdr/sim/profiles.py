"""Named GNSS receiver and vehicle profiles: parameter sets that imitate real devices and cars.

A profile is a set of ``--set`` overrides (dotted keys of
:class:`~rtkdr.sim.params.SimParams`) applied on top of a preset's defaults
and below the user's own overrides::

    preset defaults -> GNSS profile -> vehicle profile -> overrides -> per-seed draws

The defaults, ``rtk-10hz`` and ``can-50hz``, set nothing: they are the
simulator as it was, so existing seeds give byte-identical CSV files.

A GNSS profile name may carry modifiers: ``NAME[@RATEhz][+nostd]``, e.g.
``dgps-1hz@0.5hz`` (the same receiver logging at 0.5 Hz) or
``single-5hz+nostd`` (the same receiver writing no std columns, like a
plain NMEA GGA stream). ``--set gnss.rate_hz=...`` works too.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from rtkdr.sim.params import KPH_PER_MPS, ParamError


@dataclass(frozen=True)
class _Profile:
    """A named set of simulator overrides: ``description`` says what real device it imitates; ``sets`` what it changes."""

    name: str
    description: str
    sets: tuple[tuple[str, object], ...]

    @property
    def overrides(self) -> dict[str, object]:
        return dict(self.sets)


@dataclass(frozen=True)
class GnssProfile(_Profile):
    """A GNSS receiver."""

    @property
    def has_std(self) -> bool:
        """Whether the receiver writes h_std_m / std_north_m / std_east_m."""
        return bool(self.overrides.get("gnss.has_std", True))


@dataclass(frozen=True)
class VehicleProfile(_Profile):
    """A car's sensor set (CAN signals, wheel sensors, IMU)."""

    @property
    def has_imu(self) -> bool:
        return bool(self.overrides.get("imu.present", True))


DEFAULT_GNSS_PROFILE = "rtk-10hz"
DEFAULT_VEHICLE_PROFILE = "can-50hz"

_DGPS_1HZ: tuple[tuple[str, object], ...] = (
    ("gnss.rate_hz", 1.0), ("gnss.solution", "dgps"),
    ("gnss.dgps_std_m", 0.9), ("gnss.dgps_tau_s", 60.0), ("gnss.single_std_m", 1.8), ("gnss.single_tau_s", 45.0),
    ("gnss.urban_error_factor", 1.8),
    ("gnss.side_bias_open_m", 1.2), ("gnss.side_bias_urban_m", 3.0), ("gnss.side_bias_tau_s", 40.0),
    ("gnss.report_std_factor", 2.2), ("gnss.report_jitter", 0.25), ("gnss.sats_tau_s", 30.0),
    # code-phase reflections: a few metres, not the RTK presets' 8-16 m wrong-integer jumps
    ("gnss.multipath_rate_per_min", 3.0), ("gnss.multipath_min_s", 8.0), ("gnss.multipath_max_s", 25.0),
    ("gnss.multipath_peak_min_m", 2.0), ("gnss.multipath_peak_max_m", 6.0), ("gnss.multipath_fooled_prob", 0.7),
)

GNSS_PROFILES: dict[str, GnssProfile] = {
    p.name: p
    for p in (
        GnssProfile(
            "rtk-10hz",
            "Dual-band RTK receiver with a correction stream (u-blox ZED-F9P class): RTK fixed with 1.5 cm std in "
            "open sky, float/single in canyons, multipath bursts, tunnels. Exactly the simulator's original model, "
            "at the preset's own rate (5 Hz for every preset; append @10hz for 10 Hz).",
            (),
        ),
        GnssProfile(
            "rtk-5hz-float",
            "RTK receiver on a weak correction link (NTRIP over a patchy cellular link, single-band antenna): RTK float "
            "most of the time (~70 % in open sky, fixed only in spells between), reported std 0.2-1 m, 5 Hz.",
            (
                ("gnss.rate_hz", 5.0),
                ("gnss.open_float_rate_per_min", 4.0), ("gnss.open_float_min_s", 20.0), ("gnss.open_float_max_s", 70.0),
                ("gnss.float_std_m", 0.35), ("gnss.float_tau_s", 30.0), ("gnss.report_jitter", 0.35),
                ("gnss.urban_fixed_dwell_s", 6.0), ("gnss.urban_float_dwell_s", 30.0),
            ),
        ),
        GnssProfile(
            "dgps-1hz",
            "Receiver without RTK corrections (SBAS/DGPS, e.g. a u-blox M8/M9 or a phone-grade chip), logging NMEA GGA + GST "
            "at 1 Hz: fix 2 in open sky, single in canyons; errors 1-6 m, biased sideways for tens of seconds "
            "(Gauss-Markov across the road, tau 40 s) plus 2-6 m reflections in canyons; GST std 2-6 m, fair in open sky and too small in canyons.",
            _DGPS_1HZ,
        ),
        GnssProfile(
            "nmea-1hz",
            "Plain NMEA GGA/RMC receiver with no GST sentence (telematics boxes, dash cams, many USB pucks): the dgps-1hz "
            "receiver, but gnss.csv has no std columns at all, only fix, num_sv and hdop.",
            (*_DGPS_1HZ, ("gnss.has_std", False)),
        ),
        GnssProfile(
            "single-5hz",
            "Single-point receiver in a street canyon (cheap module, patch antenna, no corrections), 5 Hz: errors 5-50 m "
            "in urban zones (per-axis 9 m Gauss-Markov, a 10 m sideways bias, 10-35 m reflections), 2-8 m in open sky; "
            "its std is HDOP x 2 m (no error model), so it under-reports by 3-10x in canyons.",
            (
                ("gnss.rate_hz", 5.0), ("gnss.solution", "single"),
                ("gnss.single_std_m", 2.5), ("gnss.single_tau_s", 30.0), ("gnss.urban_error_factor", 3.5),
                ("gnss.side_bias_open_m", 2.0), ("gnss.side_bias_urban_m", 10.0), ("gnss.side_bias_tau_s", 30.0),
                ("gnss.multipath_rate_per_min", 2.0), ("gnss.multipath_peak_min_m", 10.0),
                ("gnss.multipath_peak_max_m", 35.0), ("gnss.multipath_fooled_prob", 1.0),
                ("gnss.std_from_hdop_m", 2.0), ("gnss.sats_tau_s", 30.0),
            ),
        ),
        GnssProfile(
            "lying-multipath",
            "RTK receiver that keeps a wrong integer fix under reflections (glass towers, trucks, sound walls): bursts of "
            "3-15 m error, every one reported as fix 4 with 2 cm std, as often as the preset has them in urban zones "
            "(2.5 per minute unless the preset says more) and 0.5 per minute (6-20 s) in open sky too; otherwise as rtk-10hz.",
            (
                ("gnss.multipath_open_rate_per_min", 0.5),
                ("gnss.multipath_peak_min_m", 3.0), ("gnss.multipath_peak_max_m", 15.0),
                ("gnss.multipath_fooled_prob", 1.0), ("gnss.multipath_fooled_std_m", 0.02),
            ),
        ),
    )
}

VEHICLE_PROFILES: dict[str, VehicleProfile] = {
    p.name: p
    for p in (
        VehicleProfile(
            "can-50hz",
            "Four ABS wheel speeds and the ESC yaw rate on CAN at 50 Hz (0.01 km/h, 0.01 deg/s), a 100 Hz IMU "
            "(acc x/z, gyro y) pitched 1-3 deg; yaw offset 0.1-0.5 deg/s, tyre scale +1-2.5 %. The simulator's original car.",
            (),
        ),
        VehicleProfile(
            "can-5hz-noimu",
            "OBD/CAN logger that only sees the vehicle speed and the yaw rate at 5 Hz (0.01 km/h and 0.01 deg/s steps), "
            "no IMU at all (no imu.csv).",
            (
                ("wheels.form", "speed"), ("wheels.rate_hz", 5.0), ("wheels.quantum_mps", 0.01 / KPH_PER_MPS),
                ("yaw.rate_hz", 5.0), ("yaw.quantum_dps", 0.01), ("imu.present", False),
            ),
        ),
        VehicleProfile(
            "ticks-100hz",
            "ABS wheel-pulse counters instead of speeds (96 teeth, 2.05 m tyre), 10-bit counters that wrap every "
            "~22 m, at 100 Hz; yaw rate at 50 Hz and the IMU as can-50hz.",
            (("wheels.form", "ticks"), ("wheels.rate_hz", 100.0), ("vehicle.tick_counter_bits", 10)),
        ),
        VehicleProfile(
            "big-offsets",
            "Worn or badly calibrated car: yaw-rate offset 1.5 deg/s (random sign), IMU mounted pitched 5 deg "
            "(random sign), tyres reading 4 % high; otherwise as can-50hz.",
            (
                ("yaw.offset_min_dps", 1.5), ("yaw.offset_max_dps", 1.5),
                ("imu.mount_pitch_min_deg", 5.0), ("imu.mount_pitch_max_deg", 5.0),
                ("wheels.scale_error_min", 0.04), ("wheels.scale_error_max", 0.04),
            ),
        ),
    )
}

_MODIFIERS = re.compile(r"^(?P<base>[a-z0-9-]+)(?:@(?P<rate>[0-9]*\.?[0-9]+)hz)?(?P<nostd>\+nostd)?$")


def gnss_profile(name: str) -> GnssProfile:
    """The GNSS profile ``NAME[@RATEhz][+nostd]``; raises :class:`ParamError` listing the choices."""
    m = _MODIFIERS.match(name.strip().lower()) if isinstance(name, str) else None
    base = GNSS_PROFILES.get(m.group("base")) if m else None
    if base is None:
        raise ParamError(f"unknown GNSS profile {name!r} (known: {', '.join(GNSS_PROFILES)}; "
                         "modifiers: NAME@0.5hz for another rate, NAME+nostd for no std columns)")
    if not (m.group("rate") or m.group("nostd")):
        return base
    changed: dict[str, object] = {}
    if m.group("rate"):
        rate = float(m.group("rate"))
        if not rate > 0:
            raise ParamError(f"GNSS profile {name!r}: the rate must be positive")
        changed["gnss.rate_hz"] = rate
    if m.group("nostd"):
        changed["gnss.has_std"] = False
    extra = ", ".join(f"{k}={v}" for k, v in changed.items())
    return GnssProfile(name.strip().lower(), f"{base.description} Modified: {extra}.", tuple({**dict(base.sets), **changed}.items()))


def vehicle_profile(name: str) -> VehicleProfile:
    """The vehicle profile ``name``; raises :class:`ParamError` listing the choices."""
    found = VEHICLE_PROFILES.get(name.strip().lower()) if isinstance(name, str) else None
    if found is None:
        raise ParamError(f"unknown vehicle profile {name!r} (known: {', '.join(VEHICLE_PROFILES)})")
    return found

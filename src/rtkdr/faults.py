"""Fault injection on any drive (recorded or simulated): returns a modified copy.

    from rtkdr.faults import Fault, apply_faults, parse_fault
    d2 = apply_faults(drive, [Fault("gnss-jump", 20.0, 30.0, {"jump_m": 15.0})], seed=1)
    d3 = apply_faults(drive, [parse_fault("yaw-stuck@10:25")])

Times ``t_start_s``/``t_end_s`` are relative to the drive's start (its first
sample of any stream). Each fault touches one stream (or one stream chosen by
its ``stream`` parameter) and adds a labelled segment ``fault:<name>`` to
``segments``, so the evaluator reports the fault's window on its own. Random
choices (which samples, which field, which wheel) draw from
``numpy.random.default_rng([seed, index of the fault])``: same seed, same drive.
What each fault does to the estimator, and the bound it keeps: docs/faults.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rtkdr.core.types import Fix, Imu, WheelSpeed, WheelSpeeds
from rtkdr.io.drive import Drive, Segment

OUTAGE_LABEL = "outage"
FAULT_LABEL_PREFIX = "fault:"
EARTH_RADIUS_M = 6378137.0  # metres -> degrees for position faults (WGS84 equatorial radius; cm-exact over 50 m)
from rtkdr.core.units import STANDARD_GRAVITY_MPS2 as G_MPS2  # noqa: E402
STREAM_NAMES = ("gnss", "wheels", "yaw_rate", "imu")


@dataclass(frozen=True)
class Fault:
    """One injected fault: ``name`` (see :data:`FAULTS`), its window relative to the drive start, parameters."""

    name: str
    t_start_s: float
    t_end_s: float
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.name not in FAULTS:
            raise ValueError(f"unknown fault {self.name!r} (known: {', '.join(FAULTS)})")
        if not self.t_end_s >= self.t_start_s:
            raise ValueError(f"fault {self.name}: window ends before it starts ({self.t_start_s} .. {self.t_end_s})")
        spec = FAULTS[self.name]
        unknown = set(self.params) - set(spec.defaults)
        if unknown:
            raise ValueError(f"fault {self.name}: unknown parameter(s) {', '.join(sorted(unknown))} (known: {', '.join(spec.defaults) or 'none'})")

    def param(self, key: str) -> Any:
        return self.params.get(key, FAULTS[self.name].defaults[key])


@dataclass(frozen=True)
class FaultSpec:
    apply: Callable[[Drive, float, float, "Fault", np.random.Generator], dict[str, Any]]
    defaults: dict[str, Any]
    doc: str


def _in(t: float, t0: float, t1: float) -> bool:
    return t0 <= t <= t1


def _stream(drive: Drive, name: str) -> list:
    if name not in STREAM_NAMES:
        raise ValueError(f"stream must be one of {', '.join(STREAM_NAMES)}, got {name!r}")
    return getattr(drive, name)


# ---------------------------------------------------------------------- GNSS
def _gnss_off(drive, t0, t1, f, rng):
    return {"gnss": [g for g in drive.gnss if not _in(g.t_s, t0, t1)]}


def _gnss_jump(drive, t0, t1, f, rng):
    """Every fix in the window displaced by jump_m (direction bearing_deg, random if nan), claiming RTK fixed."""
    jump = float(f.param("jump_m"))
    bearing = float(f.param("bearing_deg"))
    bearing = math.radians(bearing) if math.isfinite(bearing) else rng.uniform(0.0, 2.0 * math.pi)
    de, dn = jump * math.sin(bearing), jump * math.cos(bearing)  # compass bearing: clockwise from north
    std = float(f.param("claimed_std_m"))
    out = []
    for g in drive.gnss:
        if _in(g.t_s, t0, t1):
            dlat = math.degrees(dn / EARTH_RADIUS_M)
            dlon = math.degrees(de / (EARTH_RADIUS_M * math.cos(math.radians(g.lat_deg))))
            g = g._replace(lat_deg=g.lat_deg + dlat, lon_deg=g.lon_deg + dlon, fix=Fix.RTK_FIXED, h_std_m=std,
                           std_north_m=std / math.sqrt(2.0), std_east_m=std / math.sqrt(2.0))
        out.append(g)
    return {"gnss": out}


def _gnss_frozen(drive, t0, t1, f, rng):
    """The receiver repeats its last solution (position, fix, std) with fresh time stamps."""
    out, frozen = [], None
    for g in drive.gnss:
        if _in(g.t_s, t0, t1):
            frozen = frozen or g
            g = frozen._replace(t_s=g.t_s)
        out.append(g)
    return {"gnss": out}


def _clock_offset(drive, t0, t1, f, rng):
    """GNSS time stamps late by offset_s (receiver clock vs CAN clock) inside the window."""
    off = float(f.param("offset_s"))
    out = [g._replace(t_s=g.t_s + off) if _in(g.t_s, t0, t1) else g for g in drive.gnss]
    out.sort(key=lambda g: g.t_s)  # readers deliver time-ordered streams; the offset keeps them ordered
    return {"gnss": out}


# ---------------------------------------------------------------------- yaw rate
def _yaw_spike(drive, t0, t1, f, rng):
    """One sample every period_s gets spike_dps added (alternating sign)."""
    spike, period = math.radians(float(f.param("spike_dps"))), float(f.param("period_s"))
    out, next_t, sign = [], t0, 1.0
    for y in drive.yaw_rate:
        if _in(y.t_s, t0, t1) and y.t_s >= next_t:
            y = y._replace(yaw_rate_rps=y.yaw_rate_rps + sign * spike)
            next_t, sign = y.t_s + period, -sign
        out.append(y)
    return {"yaw_rate": out}


def _yaw_stuck(drive, t0, t1, f, rng):
    """The yaw rate frozen at value_dps (nan: the first value in the window) inside the window."""
    value = float(f.param("value_dps"))
    stuck = math.radians(value) if math.isfinite(value) else None
    out = []
    for y in drive.yaw_rate:
        if _in(y.t_s, t0, t1):
            stuck = y.yaw_rate_rps if stuck is None else stuck
            y = y._replace(yaw_rate_rps=stuck)
        out.append(y)
    return {"yaw_rate": out}


# ---------------------------------------------------------------------- wheels
def _wheel_dropout(drive, t0, t1, f, rng):
    """Every wheel reads zero inside the window (the ECU's invalid value), whatever the car does."""
    out = []
    for w in drive.wheels:
        if _in(w.t_s, t0, t1):
            if isinstance(w, WheelSpeed):
                w = w._replace(speed_mps=0.0)
            elif isinstance(w, WheelSpeeds):
                w = w._replace(fl_mps=0.0, fr_mps=0.0, rl_mps=0.0, rr_mps=0.0)
            else:
                raise ValueError("wheel-dropout needs wheel speeds (tick counters do not drop to zero)")
        out.append(w)
    return {"wheels": out}


WHEEL_FIELDS = ("fl_mps", "fr_mps", "rl_mps", "rr_mps")


def _wheel_glitch(drive, t0, t1, f, rng):
    """One wheel (``wheel``: fl|fr|rl|rr, random if empty) reads factor x its value + offset_mps."""
    name = str(f.param("wheel")) or str(rng.choice(["fl", "fr", "rl", "rr"]))
    col = f"{name}_mps"
    if col not in WHEEL_FIELDS:
        raise ValueError(f"wheel-glitch: wheel must be fl, fr, rl or rr, got {name!r}")
    factor, offset = float(f.param("factor")), float(f.param("offset_mps"))
    out = []
    for w in drive.wheels:
        if _in(w.t_s, t0, t1):
            if not isinstance(w, WheelSpeeds):
                raise ValueError("wheel-glitch needs four wheel speeds")
            w = w._replace(**{col: getattr(w, col) * factor + offset})
        out.append(w)
    return {"wheels": out}


# ---------------------------------------------------------------------- IMU
def _imu_saturation(drive, t0, t1, f, rng):
    """A violent shake (amplitude amp_g) clipped at the rails: +/- rail_g on the accelerometers, +/- rail_dps on the gyros."""
    rail_a, rail_w = float(f.param("rail_g")) * G_MPS2, math.radians(float(f.param("rail_dps")))
    amp_a, amp_w = float(f.param("amp_g")) * G_MPS2, 2.0 * rail_w
    freq = float(f.param("freq_hz"))
    out = []
    for s in drive.imu:
        if _in(s.t_s, t0, t1):
            ph = 2.0 * math.pi * freq * (s.t_s - t0)
            clip_a = lambda x, k: float(np.clip(x + amp_a * math.sin(ph + k), -rail_a, rail_a)) if math.isfinite(x) else x  # noqa: E731
            clip_w = lambda x, k: float(np.clip(x + amp_w * math.sin(ph + k), -rail_w, rail_w)) if math.isfinite(x) else x  # noqa: E731
            s = Imu(s.t_s, clip_a(s.acc_x_mps2, 0.0), clip_a(s.acc_y_mps2, 1.0), clip_a(s.acc_z_mps2, 2.0),
                    clip_w(s.gyro_x_rps, 0.5), clip_w(s.gyro_y_rps, 1.5), clip_w(s.gyro_z_rps, 2.5))
        out.append(s)
    return {"imu": out}


# ---------------------------------------------------------------------- any stream
BAD_VALUES = (math.nan, math.inf, -math.inf)


def _numeric_fields(sample) -> list[str]:
    """The fields a nan can reach: every float value field (not the reverse flag, not the time stamp).

    A nan time stamp cannot be merged by time into one stream (the replay orders samples by t_s);
    the engine's own guard against it is exercised by tests/test_properties.py instead.
    """
    return [k for k, v in sample._asdict().items() if isinstance(v, float) and not isinstance(v, bool) and k != "t_s"]


def _nan(drive, t0, t1, f, rng):
    """A share ``fraction`` of the stream's samples in the window get nan/+inf/-inf in one random float field."""
    name = str(f.param("stream"))
    frac = float(f.param("fraction"))
    out = []
    for s in _stream(drive, name):
        if _in(s.t_s, t0, t1) and rng.random() < frac:
            fields = _numeric_fields(s)
            s = s._replace(**{fields[int(rng.integers(len(fields)))]: BAD_VALUES[int(rng.integers(len(BAD_VALUES)))]})
        out.append(s)
    return {name: out}


def _duplicates(drive, t0, t1, f, rng):
    """Every sample of the stream in the window delivered twice (a logger that re-sends)."""
    name = str(f.param("stream"))
    out = []
    for s in _stream(drive, name):
        out.append(s)
        if _in(s.t_s, t0, t1):
            out.append(s)
    return {name: out}


def _out_of_order(drive, t0, t1, f, rng):
    """Adjacent samples swapped (a share ``fraction`` of the pairs in the window): the second comes out older."""
    name = str(f.param("stream"))
    frac = float(f.param("fraction"))
    out = list(_stream(drive, name))
    i = 0
    while i < len(out) - 1:
        if _in(out[i].t_s, t0, t1) and rng.random() < frac:
            out[i], out[i + 1] = out[i + 1], out[i]
            i += 2
        else:
            i += 1
    return {name: out}


def _time_jump(drive, t0, t1, f, rng):
    """The stream's clock jumps forwards by jump_s at t_start and back at t_end (stamps in the window + jump_s)."""
    name = str(f.param("stream"))
    jump = float(f.param("jump_s"))
    return {name: [s._replace(t_s=s.t_s + jump) if _in(s.t_s, t0, t1) else s for s in _stream(drive, name)]}


def _stream_stops(drive, t0, t1, f, rng):
    """The stream stops for good at t_start (t_end is ignored: the segment runs to the drive's end)."""
    name = str(f.param("stream"))
    return {name: [s for s in _stream(drive, name) if s.t_s < t0]}


FAULTS: dict[str, FaultSpec] = {
    "gnss-off": FaultSpec(_gnss_off, {}, "no GNSS fixes in the window (a tunnel, a cable)"),
    "gnss-jump": FaultSpec(_gnss_jump, {"jump_m": 10.0, "bearing_deg": math.nan, "claimed_std_m": 0.02},
                           "every fix displaced by jump_m while the receiver claims RTK fixed with claimed_std_m"),
    "gnss-frozen": FaultSpec(_gnss_frozen, {}, "the same solution repeated with fresh time stamps"),
    "yaw-spike": FaultSpec(_yaw_spike, {"spike_dps": 80.0, "period_s": 0.5}, "one yaw-rate sample every period_s off by spike_dps"),
    "yaw-stuck": FaultSpec(_yaw_stuck, {"value_dps": math.nan}, "yaw rate frozen at value_dps (nan: its value at the start)"),
    "wheel-dropout": FaultSpec(_wheel_dropout, {}, "every wheel speed reads zero while the car moves"),
    "wheel-glitch": FaultSpec(_wheel_glitch, {"wheel": "rl", "factor": 1.0, "offset_mps": 3.0}, "one wheel reads factor x v + offset_mps"),
    "imu-saturation": FaultSpec(_imu_saturation, {"rail_g": 2.0, "rail_dps": 250.0, "amp_g": 4.0, "freq_hz": 17.0},
                                "a shake of amp_g clipped at the IMU's rails"),
    "nan": FaultSpec(_nan, {"stream": "wheels", "fraction": 0.3}, "nan/inf in a random float field (time included) of a share of one stream's samples"),
    "duplicates": FaultSpec(_duplicates, {"stream": "wheels"}, "every sample of one stream twice"),
    "out-of-order": FaultSpec(_out_of_order, {"stream": "wheels", "fraction": 0.3}, "adjacent samples of one stream swapped"),
    "time-jump": FaultSpec(_time_jump, {"stream": "wheels", "jump_s": 2.0}, "one stream's clock jumps forwards by jump_s and back"),
    "stream-stops": FaultSpec(_stream_stops, {"stream": "wheels"}, "one stream stops for good at t_start"),
    "clock-offset": FaultSpec(_clock_offset, {"offset_s": 0.3}, "GNSS stamped offset_s late against the CAN clock"),
}


def drive_start_s(drive: Drive) -> float:
    return drive.t_range_s[0]


def apply_faults(drive: Drive, faults: list[Fault] | tuple[Fault, ...], seed: int = 0) -> Drive:
    """A copy of ``drive`` with every fault applied in order, each with a ``fault:<name>`` segment."""
    t_start, t_end = drive.t_range_s
    segments = list(drive.segments)
    for index, fault in enumerate(faults):
        spec = FAULTS[fault.name]
        t0, t1 = t_start + fault.t_start_s, t_start + fault.t_end_s
        if fault.name == "stream-stops":
            t1 = max(t1, t_end)
        rng = np.random.default_rng([seed, index])
        drive = drive.replace_streams(**spec.apply(drive, t0, t1, fault, rng))
        segments.append(Segment(t0, t1, FAULT_LABEL_PREFIX + fault.name))
    return drive.replace_streams(segments=segments)


def parse_fault(text: str, duration_s: float | None = None) -> Fault:
    """``NAME[@t0:t1][,key=value...]`` (times in s from the drive start) -> :class:`Fault`.

    Without a window the fault covers the middle third of ``duration_s`` (needed then).
    Values: numbers, or words (``stream=imu``, ``wheel=fr``).
    """
    head, *kv = text.split(",")
    name, _, window = head.partition("@")
    name = name.strip()
    if window:
        a, sep, b = window.partition(":")
        if not sep:
            raise ValueError(f"--fault {text!r}: the window is t0:t1 (seconds from the drive start)")
        t0, t1 = float(a), float(b)
    else:
        if duration_s is None:
            raise ValueError(f"--fault {text!r}: give a window NAME@t0:t1")
        t0, t1 = duration_s / 3.0, 2.0 * duration_s / 3.0
    params: dict[str, Any] = {}
    for item in kv:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--fault {text!r}: parameters are key=value, got {item!r}")
        try:
            params[key.strip()] = float(value)
        except ValueError:
            params[key.strip()] = value.strip()
    return Fault(name, t0, t1, params)


def write_fault_tables(drive: Drive, folder: str | Path) -> list[str]:
    """Write the (faulty) streams and segments of ``drive`` over the CSV tables of ``folder``; returns the file names.

    Written to files, a fault meets the readers' own checks first: a row with nan in a
    required column or out of time order is rejected (and counted) when the folder is read.
    """
    from rtkdr.io.convert import drive_tables, write_csv_table

    folder = Path(folder)
    tables, _ = drive_tables(drive)
    names = []
    for name in ("gnss", "wheels", "yaw_rate", "imu", "segments"):
        if name in tables:
            write_csv_table(tables[name], folder / f"{name}.csv", f"rtkdr faults injected: {name}")
            names.append(f"{name}.csv")
    return names


def gnss_outage(drive: Drive, t_start_s: float, t_end_s: float) -> Drive:
    """Remove every GNSS fix in [t_start_s, t_end_s] (absolute times; a tunnel the receiver never saw the end of)."""
    kept = [g for g in drive.gnss if not (t_start_s <= g.t_s <= t_end_s)]
    return drive.replace_streams(gnss=kept, segments=[*drive.segments, Segment(t_start_s, t_end_s, OUTAGE_LABEL)])


def mid_gnss_outage(drive: Drive, duration_s: float) -> Drive:
    """A GNSS outage of ``duration_s`` centred on the middle of the drive's GNSS."""
    t0, t1 = drive.gnss[0].t_s, drive.gnss[-1].t_s
    mid = 0.5 * (t0 + t1)
    return gnss_outage(drive, mid - 0.5 * duration_s, mid + 0.5 * duration_s)


__all__ = ["FAULTS", "Fault", "FaultSpec", "apply_faults", "gnss_outage", "mid_gnss_outage", "parse_fault", "write_fault_tables"]

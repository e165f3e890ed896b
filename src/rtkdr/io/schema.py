"""The drive format's columns, one table per stream (docs/drive_format.md): the reader and every writer use it.

A :class:`Column` says what a CSV column holds: its name (the unit is in the
name), the record field it fills (SI inside), the unit in the file, the factor
from the file's unit to SI (``si = file_value * si_factor``), the decimals
writers that round use (the drive reader, ``rtkdr convert``, the simulator and
the fault writer; the live recorder writes the shortest exact form instead),
and whether a row needs the value to be kept.

Decimals are the format's precision, the finest any writer used before this
table existed, so no writer lost precision by adopting it: 1e-10 deg (~0.01
mm) for positions, 1 us for times, 1e-6 for speeds, rates, accelerations and
the receiver's course, 1e-3 for wheel ticks and HDOP. A simulated sensor may
quantise coarser than that (the simulator's receiver gives HDOP to 0.01 and
its speed to 1 mm/s, like NMEA): the simulator writes its own resolution,
capped by these decimals (:func:`capped_format`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from enum import StrEnum

from rtkdr.core.units import DEG_TO_RAD as DEG  # noqa: E402


class Stream(StrEnum):
    """The tables of a drive folder (the file is ``<stream>.csv``) and the fused track."""

    GNSS = "gnss"
    WHEELS = "wheels"
    YAW_RATE = "yaw_rate"
    IMU = "imu"
    REFERENCE = "reference"
    SEGMENTS = "segments"
    TRACK = "track"


class Kind(StrEnum):
    FLOAT = "float"
    INT = "int"  # an integer code or count (written without decimals)
    BOOL = "bool"  # 0/1
    TEXT = "text"


@dataclass(frozen=True)
class Column:
    """One CSV column: ``name`` (unit in it) <-> record field ``field`` in SI (``si = value * si_factor``)."""

    name: str
    field: str
    unit: str
    si_factor: float = 1.0
    decimals: int = 6
    required: bool = False
    kind: Kind = Kind.FLOAT
    read: bool = True  # False: written by the simulator for people and plots, not read into the drive

    @property
    def float_format(self) -> str:
        """The printf format of this column's values in a written table."""
        if self.kind == Kind.FLOAT:
            return f"%.{self.decimals}f"
        return "%d" if self.kind in (Kind.INT, Kind.BOOL) else "%s"


def _t(name: str = "t_s", field: str | None = None) -> Column:
    return Column(name, field or name, "s", 1.0, 6, True)


_LAT = Column("lat_deg", "lat_deg", "deg", 1.0, 10, True)
_LON = Column("lon_deg", "lon_deg", "deg", 1.0, 10, True)

GNSS: tuple[Column, ...] = (
    _t(),
    _LAT,
    _LON,
    Column("height_m", "height_m", "m", 1.0, 4),
    Column("fix", "fix", "NMEA GGA quality", 1.0, 0, kind=Kind.INT),
    Column("h_std_m", "h_std_m", "m", 1.0, 4),
    Column("std_north_m", "std_north_m", "m", 1.0, 4),
    Column("std_east_m", "std_east_m", "m", 1.0, 4),
    Column("num_sv", "num_sv", "satellites", 1.0, 0, kind=Kind.INT),
    Column("hdop", "hdop", "1", 1.0, 3),
    Column("speed_mps", "speed_mps", "m/s", 1.0, 6),
    Column("course_deg", "course_rad", "deg", DEG, 6),
)

WHEEL_SPEED: tuple[Column, ...] = (_t(), Column("speed_mps", "speed_mps", "m/s", 1.0, 6, True))
WHEEL_SPEEDS: tuple[Column, ...] = (_t(), *(Column(f"{w}_mps", f"{w}_mps", "m/s", 1.0, 6, True) for w in ("fl", "fr", "rl", "rr")))
WHEEL_TICKS: tuple[Column, ...] = (_t(), *(Column(f"{w}_ticks", f"{w}_ticks", "ticks", 1.0, 3, True) for w in ("fl", "fr", "rl", "rr")))
REVERSE = Column("reverse", "reverse", "0/1", 1.0, 0, kind=Kind.BOOL)
WHEEL_FORMS: dict[str, tuple[Column, ...]] = {"speed": WHEEL_SPEED, "four": WHEEL_SPEEDS, "ticks": WHEEL_TICKS}
"""wheels.csv holds one of three forms (then ``reverse``); the reader picks ticks, then four, then speed."""

YAW_RATE: tuple[Column, ...] = (_t(), Column("yaw_rate_dps", "yaw_rate_rps", "deg/s", DEG, 6, True))

IMU: tuple[Column, ...] = (
    _t(),
    Column("acc_x_mps2", "acc_x_mps2", "m/s^2", 1.0, 6),
    Column("acc_y_mps2", "acc_y_mps2", "m/s^2", 1.0, 6),
    Column("acc_z_mps2", "acc_z_mps2", "m/s^2", 1.0, 6),
    Column("gyro_x_dps", "gyro_x_rps", "deg/s", DEG, 6),
    Column("gyro_y_dps", "gyro_y_rps", "deg/s", DEG, 6),
    Column("gyro_z_dps", "gyro_z_rps", "deg/s", DEG, 6),
)

REFERENCE: tuple[Column, ...] = (
    _t(),
    _LAT,
    _LON,
    Column("height_m", "height_m", "m", 1.0, 4),
    Column("heading_deg", "heading_deg", "deg", 1.0, 6),  # compass degrees in the Reference record too
    Column("speed_mps", "speed_mps", "m/s", 1.0, 6),
    Column("reverse", "reverse", "0/1", 1.0, 0, kind=Kind.BOOL, read=False),
    Column("slope_deg", "slope_deg", "deg", 1.0, 6, read=False),
    Column("yaw_rate_dps", "yaw_rate_dps", "deg/s", 1.0, 6, read=False),
    Column("lane_id", "lane_id", "", 1.0, 0, kind=Kind.TEXT, read=False),
)

SEGMENTS: tuple[Column, ...] = (
    _t("t_start_s"),
    _t("t_end_s"),
    Column("label", "label", "", 1.0, 0, True, Kind.TEXT),
)

def _track(name: str, field: str | None = None, decimals: int = 4, si_factor: float = 1.0, kind: Kind = Kind.FLOAT, unit: str = "") -> Column:
    return Column(name, field or name, unit, si_factor, decimals, name in ("t_s", "lat_deg", "lon_deg"), kind)


TRACK: tuple[Column, ...] = (
    _track("t_s", decimals=6, unit="s"),
    _track("lat_deg", decimals=9, unit="deg"),
    _track("lon_deg", decimals=9, unit="deg"),
    _track("heading_deg", unit="deg"),  # compass degrees in the Track too
    _track("h_std_m", unit="m"),
    _track("mode", kind=Kind.TEXT),
    _track("status", kind=Kind.TEXT),
    _track("east_m", unit="m"),
    _track("north_m", unit="m"),
    _track("speed_mps", unit="m/s"),
    _track("slope_deg", "slope_rad", si_factor=DEG, unit="deg"),
    _track("yaw_offset_dps", "yaw_offset_rps", decimals=5, si_factor=DEG, unit="deg/s"),
    _track("mount_pitch_deg", "mount_pitch_rad", si_factor=DEG, unit="deg"),
    _track("wheel_scale", decimals=6, unit="1"),
    _track("validation_error_m", unit="m"),
    _track("gnss_trusted", kind=Kind.BOOL),
    _track("gnss_reject_reason", kind=Kind.TEXT),
    _track("heading_std_deg", "heading_std_rad", si_factor=DEG, unit="deg"),
    _track("correction_m", unit="m"),
    _track("standstill", kind=Kind.BOOL),
    _track("reverse", kind=Kind.BOOL),
    _track("faults", kind=Kind.TEXT),
)
"""The fused track rtkdr run writes (docs/drive_format.md "The fused track"); positions may be empty (mode init)."""

STREAMS: dict[Stream, tuple[Column, ...]] = {
    Stream.GNSS: GNSS,
    Stream.WHEELS: (*WHEEL_SPEED, *WHEEL_SPEEDS[1:], *WHEEL_TICKS[1:], REVERSE),
    Stream.YAW_RATE: YAW_RATE,
    Stream.IMU: IMU,
    Stream.REFERENCE: REFERENCE,
    Stream.SEGMENTS: SEGMENTS,
    Stream.TRACK: TRACK,
}
"""Every column a stream's table may have, in file order."""


def column(stream: Stream | str, name: str) -> Column:
    """The column ``name`` of ``stream``'s table (KeyError if the format has no such column)."""
    for c in STREAMS[Stream(stream)]:
        if c.name == name:
            return c
    raise KeyError(f"{stream}.csv has no column '{name}'")


def required_names(columns: tuple[Column, ...]) -> tuple[str, ...]:
    return tuple(c.name for c in columns if c.required and c.read)


def optional_names(columns: tuple[Column, ...]) -> tuple[str, ...]:
    return tuple(c.name for c in columns if not c.required and c.read and c.kind != Kind.TEXT)


def table_formats(stream: Stream | str, names: list[str] | tuple[str, ...]) -> dict[str, str]:
    """The schema's printf format for each of ``names`` that ``stream``'s table knows."""
    known = {c.name: c for c in STREAMS[Stream(stream)]}
    return {n: known[n].float_format for n in names if n in known}


_FIXED = re.compile(r"%\.(\d+)f")


def capped_format(stream: Stream | str, name: str, own: str | None) -> str:
    """The format a writer with its own resolution (``own``, e.g. ``"%.2f"`` or ``"%d"``) uses for a column:
    its own where it is coarser than the format's decimals, the format's otherwise (and without one)."""
    known = {c.name: c for c in STREAMS[Stream(stream)]}
    if name not in known:
        if own is None:
            raise KeyError(f"{stream}.csv has no column '{name}' and the writer gives no format for it")
        return own
    c = known[name]
    m = _FIXED.fullmatch(own or "")
    if c.kind == Kind.FLOAT and m is not None:
        return f"%.{min(int(m.group(1)), c.decimals)}f"
    if c.kind == Kind.FLOAT and own == "%d":
        return own  # whole counts (simulated tick counters)
    return c.float_format

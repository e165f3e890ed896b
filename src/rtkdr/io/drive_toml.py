"""The drive.toml schema: every section and key rtkdr knows, with its type; anything else is an error.

A typo'd key (``track_widht_m``) would otherwise be ignored and silently change
results; a wrong type (``track_width_m = "wide"``) would end in a traceback
deep in the estimator. :func:`validate_drive_toml` names the file, the
section, the key and the expected type. ``[can]`` has its own, richer check
(:func:`rtkdr.io.readers.canmap.parse_can_map`) and is only required to be a table here.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

from rtkdr.io.errors import DriveFormatError

TEXT = "text"
NUMBER = "number"
INTEGER = "integer"
BOOLEAN = "true/false"
DATE = "date (YYYY-MM-DD)"

TOP = ""  # the keys before any [section]
SCHEMA: dict[str, dict[str, str]] = {
    TOP: {"name": TEXT, "description": TEXT, "licence": TEXT, "license": TEXT, "source": TEXT, "time": TEXT, "notes": TEXT,
          "video": TEXT, "video_offset_s": NUMBER},  # the drive's video (docs/drive_format.md "Video")
    "vehicle": {
        "model": TEXT, "wheelbase_m": NUMBER, "track_width_m": NUMBER, "ticks_per_rev": NUMBER, "wheel_circumference_m": NUMBER,
        "ticks_wrap": NUMBER, "wheel_latency_s": NUMBER, "yaw_rate_latency_s": NUMBER, "imu_latency_s": NUMBER, "notes": TEXT,
        "yaw_rate_scale": NUMBER, "wheel_speed_scale": NUMBER,  # sensor conventions (rtkdr.check.transform, docs/check.md)
    },
    "gnss": {
        "receiver": TEXT, "height": TEXT, "has_std": BOOLEAN, "rate_hz": NUMBER, "date": DATE, "leap_seconds": INTEGER,
        "pos_time_system": TEXT, "notes": TEXT,
    },
    "imu": {"model": TEXT, "rate_hz": NUMBER, "rotation": TEXT, "notes": TEXT, "axes": TEXT, "gyro_z_scale": NUMBER},
    "projection": {"crs": TEXT},
    "read": {"reorder_window_s": NUMBER},  # how late a table's sample may be and still be sorted in (rtkdr.io.tables)
    "sim": {"scenario": TEXT, "seed": INTEGER, "truth": TEXT, "lanes": TEXT, "gnss_profile": TEXT, "vehicle_profile": TEXT},
    "can": {},  # checked by parse_can_map
}
POSITIVE = {("vehicle", "track_width_m"), ("vehicle", "wheelbase_m"), ("gnss", "rate_hz"), ("imu", "rate_hz"), ("vehicle", "wheel_speed_scale")}
NON_NEGATIVE = {("vehicle", "ticks_per_rev"), ("vehicle", "wheel_circumference_m"), ("vehicle", "ticks_wrap"),
                ("read", "reorder_window_s")}


def _type_ok(kind: str, value: Any) -> bool:
    if kind == TEXT:
        return isinstance(value, str)
    if kind == BOOLEAN:
        return isinstance(value, bool)
    if kind == INTEGER:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == NUMBER:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == DATE:
        if isinstance(value, dt.date):
            return True
        try:
            dt.date.fromisoformat(str(value))
            return True
        except ValueError:
            return False
    raise AssertionError(kind)


def validate_drive_toml(config: dict[str, Any], path: str | Path) -> None:
    """Raise DriveFormatError for an unknown section or key, or a value of the wrong type."""
    sections = [s for s in SCHEMA if s]
    for key, value in config.items():
        if isinstance(value, dict):
            if key not in SCHEMA or key == TOP:
                raise DriveFormatError(path, f"unknown section [{key}]; known sections: {', '.join(f'[{s}]' for s in sections)}")
            _check_section(key, value, path)
        else:
            if key in SCHEMA and key != TOP:
                raise DriveFormatError(path, f"'{key}' must be a table [{key}], not {type(value).__name__} {value!r}")
            _check_key(TOP, key, value, path)


def _check_section(section: str, body: dict[str, Any], path: str | Path) -> None:
    if section == "can":
        return
    for key, value in body.items():
        _check_key(section, key, value, path)


def _where(section: str) -> str:
    return f"section [{section}]" if section else "top level (before any [section])"


def _check_key(section: str, key: str, value: Any, path: str | Path) -> None:
    known = SCHEMA[section]
    if key not in known:
        raise DriveFormatError(path, f"{_where(section)}: unknown key '{key}'; known keys: {', '.join(known)}")
    kind = known[key]
    if not _type_ok(kind, value):
        raise DriveFormatError(path, f"{_where(section)}, key '{key}' = {value!r}: expected {kind}, got {type(value).__name__}")
    if (section, key) in POSITIVE and not value > 0:
        raise DriveFormatError(path, f"{_where(section)}, key '{key}' = {value!r}: must be > 0")
    if (section, key) in NON_NEGATIVE and value < 0:
        raise DriveFormatError(path, f"{_where(section)}, key '{key}' = {value!r}: must be >= 0")

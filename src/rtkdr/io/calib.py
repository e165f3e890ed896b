"""Calibration that persists between drives: a small versioned JSON file.

    {"format": "rtkdr-calibration", "version": 1,
     "yaw_offset_dps": -0.41, "mount_pitch_deg": 1.2, "wheel_scale": 1.009, "gnss_latency_s": 0.0,
     "vehicle": "...", "drive": "...", "saved_utc": "2026-12-12T13:00:00Z"}

Edge units (degrees) in the file, SI in :class:`rtkdr.core.Calibration`. A file
that is not JSON, is of another format or version, or has a missing or absurd
value is refused with a message naming the file and the field.
"""

from __future__ import annotations

import json
import math
from datetime import datetime, timezone
from pathlib import Path

from rtkdr.core import Calibration

FORMAT = "rtkdr-calibration"
VERSION = 1
LIMITS = {  # field: (low, high) plausible range; beyond it the file is refused
    "yaw_offset_dps": (-10.0, 10.0),
    "mount_pitch_deg": (-30.0, 30.0),
    "wheel_scale": (0.5, 1.5),
    "gnss_latency_s": (-2.0, 2.0),
}


class CalibrationFileError(ValueError):
    pass


def save_calibration(cal: Calibration, path: str | Path, *, vehicle: str = "", drive: str = "") -> None:
    body = {
        "format": FORMAT,
        "version": VERSION,
        "yaw_offset_dps": math.degrees(cal.yaw_offset_rps),
        "mount_pitch_deg": math.degrees(cal.mount_pitch_rad),
        "wheel_scale": cal.wheel_scale,
        "gnss_latency_s": cal.gnss_latency_s,
        "vehicle": vehicle,
        "drive": drive,
        "saved_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }
    Path(path).write_text(json.dumps(body, indent=2) + "\n")


def load_calibration(path: str | Path) -> Calibration:
    path = Path(path)
    try:
        body = json.loads(path.read_text())
    except OSError as exc:
        raise CalibrationFileError(f"{path}: cannot read calibration: {exc.strerror}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CalibrationFileError(f"{path}: not a calibration file (not JSON: {exc})") from exc
    if not isinstance(body, dict) or body.get("format") != FORMAT:
        found = body.get("format") if isinstance(body, dict) else type(body).__name__
        raise CalibrationFileError(f"{path}: not an rtkdr calibration file (format {found!r}, expected {FORMAT!r})")
    if body.get("version") != VERSION:
        raise CalibrationFileError(f"{path}: calibration version {body.get('version')!r} is not supported (this rtkdr reads version {VERSION})")
    values = {}
    for name, (lo, hi) in LIMITS.items():
        v = body.get(name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CalibrationFileError(f"{path}: field '{name}' must be a finite number, got {v!r}")
        if not lo <= v <= hi:
            raise CalibrationFileError(f"{path}: field '{name}' = {v} is outside the plausible range [{lo}, {hi}]")
        values[name] = float(v)
    return Calibration(
        yaw_offset_rps=math.radians(values["yaw_offset_dps"]),
        mount_pitch_rad=math.radians(values["mount_pitch_deg"]),
        wheel_scale=values["wheel_scale"],
        gnss_latency_s=values["gnss_latency_s"],
        learned=True,
    )

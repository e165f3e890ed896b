"""Calibration that persists between drives: a small versioned JSON file.

    {"format": "rtkdr-calibration", "version": 1,
     "yaw_offset_dps": -0.41, "mount_pitch_deg": 1.2, "wheel_scale": 1.009, "gnss_latency_s": 0.0,
     "vehicle": "...", "drive": "...", "saved_utc": "2026-12-12T13:00:00Z"}

Edge units (degrees) in the file, SI in :class:`rtkdr.core.Calibration`. A file
that is not JSON, is of another format or version, or has a missing or absurd
value is refused with a message naming the file and the field.

Each value may carry its confidence, a 1-sigma (``yaw_offset_std_dps``,
``wheel_scale_std``: the Kalman fusion's at the end of the drive; absent or
null = unknown). :func:`choose_saved` keeps a file's value rather than replace
it with a less certain one, unless the new one differs by more than
``EVIDENCE_SIGMA`` combined sigmas (evidence that the car changed, e.g. new
tyres), and says which it kept.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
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


EVIDENCE_SIGMA = 3.0  # a less certain value replaces a file's only when this many combined sigmas away from it
STD_FIELDS = {"yaw_offset_std_dps": (0.0, 10.0), "wheel_scale_std": (0.0, 0.5)}


class CalibrationFileError(ValueError):
    pass


@dataclass(frozen=True)
class CalibrationStd:
    """1-sigma of each calibration value (SI; nan = unknown)."""

    yaw_offset_rps: float = math.nan
    wheel_scale: float = math.nan


def save_calibration(cal: Calibration, path: str | Path, *, vehicle: str = "", drive: str = "",
                     std: CalibrationStd | None = None) -> None:
    s = std or CalibrationStd()
    body = {
        "format": FORMAT,
        "version": VERSION,
        "yaw_offset_dps": math.degrees(cal.yaw_offset_rps),
        "mount_pitch_deg": math.degrees(cal.mount_pitch_rad),
        "wheel_scale": cal.wheel_scale,
        "gnss_latency_s": cal.gnss_latency_s,
        "yaw_offset_std_dps": math.degrees(s.yaw_offset_rps) if math.isfinite(s.yaw_offset_rps) else None,
        "wheel_scale_std": s.wheel_scale if math.isfinite(s.wheel_scale) else None,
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


def load_calibration_std(path: str | Path) -> CalibrationStd:
    """The confidence a calibration file carries (nan where it has none: a file saved before they were kept)."""
    load_calibration(path)  # the same checks (and messages) first
    body = json.loads(Path(path).read_text())
    values = {}
    for name, (lo, hi) in STD_FIELDS.items():
        v = body.get(name)
        if v is None:
            values[name] = math.nan
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and lo <= v <= hi):
            raise CalibrationFileError(f"{path}: field '{name}' must be null or a number in [{lo}, {hi}], got {v!r}")
        values[name] = float(v)
    return CalibrationStd(math.radians(values["yaw_offset_std_dps"]), values["wheel_scale_std"])


def choose_saved(old: tuple[Calibration, CalibrationStd] | None, new: tuple[Calibration, CalibrationStd]
                 ) -> tuple[Calibration, CalibrationStd, list[str]]:
    """What ``--save-calib`` writes: per value with a confidence, the new one unless it is less certain than the
    file's and within EVIDENCE_SIGMA combined sigmas of it (then the file's is kept). Notes in words, one per value."""
    cal, std = new
    notes = []
    fields = (("wheel_scale", "wheel_scale", 1.0, "", "{:.5f}"), ("yaw_offset_rps", "yaw_offset", math.degrees(1.0), " deg/s", "{:.4f}"))
    keep: dict[str, float] = {}
    keep_std: dict[str, float] = {}
    for attr, label, k, unit, fmt in fields:
        v_new, s_new = getattr(cal, attr), getattr(std, attr)
        said = f"{label} {fmt.format(v_new * k)}{unit} " + (f"+/- {fmt.format(s_new * k)}" if math.isfinite(s_new) else "(confidence unknown)")
        if old is None:
            notes.append(f"{said} (learned)")
            continue
        v_old, s_old = getattr(old[0], attr), getattr(old[1], attr)
        less_certain = math.isfinite(s_old) and not (math.isfinite(s_new) and s_new <= s_old)
        comb = math.hypot(s_old, s_new) if math.isfinite(s_new) else math.inf
        if less_certain and not abs(v_new - v_old) > EVIDENCE_SIGMA * comb:
            keep[attr], keep_std[attr] = v_old, s_old
            notes.append(f"{label} {fmt.format(v_old * k)}{unit} +/- {fmt.format(s_old * k)} kept from the file "
                         f"(this session's {said.split(' ', 1)[1]} is less certain and within {EVIDENCE_SIGMA:g} sigma of it)")
        elif less_certain:
            notes.append(f"{said} (learned: {abs(v_new - v_old) / comb:.1f} sigma from the file's {fmt.format(v_old * k)}, "
                         "evidence of a change)")
        else:
            notes.append(f"{said} (learned)")
    if keep:
        cal = Calibration(yaw_offset_rps=keep.get("yaw_offset_rps", cal.yaw_offset_rps), mount_pitch_rad=cal.mount_pitch_rad,
                          wheel_scale=keep.get("wheel_scale", cal.wheel_scale), gnss_latency_s=cal.gnss_latency_s,
                          learned=cal.learned)
        std = CalibrationStd(yaw_offset_rps=keep_std.get("yaw_offset_rps", std.yaw_offset_rps),
                             wheel_scale=keep_std.get("wheel_scale", std.wheel_scale))
    return cal, std, notes

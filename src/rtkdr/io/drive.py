"""Read a drive folder (docs/drive_format.md) into typed sample streams.

``load_drive(folder)`` reads the CSV tables that are present; where a stream
has no CSV table, raw device logs in the folder (NMEA, UBX, RTKLIB .pos, CAN
logs with the drive.toml ``[can]`` map) stand in for it, read by
:mod:`rtkdr.io.rawlogs`. Every skipped record is counted in ``Drive.reports``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import partial
from itertools import repeat
from pathlib import Path
from typing import Any

import numpy as np

from rtkdr.core.types import GnssFix, Imu, WheelSpeed, WheelSpeeds, WheelTicks, YawRate
from rtkdr.io import schema, timescale
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.parquet_tables import PARQUET_SUFFIX
from rtkdr.io.tables import REORDER_WINDOW_S, SECONDS, TimeRules, paused_gc, read_header, read_table

DEG = schema.DEG

GNSS_OPTIONAL = schema.optional_names(schema.GNSS)
WHEEL_FORMS = {form: tuple(c.name for c in cols[1:]) for form, cols in schema.WHEEL_FORMS.items()}
IMU_COLUMNS = tuple(c.name for c in schema.IMU[1:])
VEHICLE_KEYS = ("ticks_per_rev", "wheel_circumference_m", "ticks_wrap", "track_width_m")  # drive.toml [vehicle] -> Params.vehicle
LATENCY_KEYS = ("wheel_latency_s", "yaw_rate_latency_s", "imu_latency_s")  # drive.toml [vehicle] -> Params.dr


@dataclass(frozen=True)
class Reference:
    """Reference trajectory (truth for evaluation only): arrays of shape (n,)."""

    t_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    height_m: np.ndarray
    heading_deg: np.ndarray  # true compass heading; nan where the file has none
    speed_mps: np.ndarray


@dataclass(frozen=True)
class Segment:
    t_start_s: float
    t_end_s: float
    label: str


@dataclass(frozen=True)
class Drive:
    """One drive: sample streams (time-ordered, SI) plus what evaluation needs."""

    name: str
    folder: Path
    config: dict[str, Any]
    gnss: list[GnssFix]
    wheels: list[WheelSpeed | WheelSpeeds | WheelTicks]
    yaw_rate: list[YawRate]
    imu: list[Imu]
    reference: Reference | None
    segments: list[Segment]
    reports: list[ReadReport] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)

    def vehicle_overrides(self) -> dict[str, Any]:
        """Params overrides the folder implies (tick geometry from drive.toml [vehicle])."""
        vehicle = self.config.get("vehicle", {})
        out = {f"vehicle.{k}": float(vehicle[k]) for k in VEHICLE_KEYS if k in vehicle}
        out.update({f"dr.{k}": float(vehicle[k]) for k in LATENCY_KEYS if k in vehicle})
        return out

    @property
    def t_range_s(self) -> tuple[float, float]:
        ts = [s[0].t_s for s in (self.gnss, self.wheels, self.yaw_rate, self.imu) if s]
        te = [s[-1].t_s for s in (self.gnss, self.wheels, self.yaw_rate, self.imu) if s]
        return (min(ts), max(te)) if ts else (math.nan, math.nan)

    def replace_streams(self, **streams) -> "Drive":
        """A copy with some streams replaced (fault injection, outages in tests)."""
        from dataclasses import replace

        return replace(self, **streams)


def read_drive_toml(folder: Path) -> dict[str, Any]:
    path = folder / "drive.toml"
    if not path.exists():
        return {}
    try:
        config = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise DriveFormatError(path, f"not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise DriveFormatError(path, f"not a text file (UTF-8): {exc}") from exc
    from rtkdr.io.drive_toml import validate_drive_toml

    validate_drive_toml(config, path)
    return config


def _opt(table, name: str, n: int) -> np.ndarray:
    return table[name] if name in table.columns else np.full(n, math.nan)


def _si_columns(tab, columns: tuple[schema.Column, ...]) -> dict[str, np.ndarray]:
    """Record field -> SI values (shape (n,)) for the schema's columns; absent optional ones nan."""
    n = len(tab)
    return {c.field: _opt(tab, c.name, n) * c.si_factor if c.si_factor != 1.0 else _opt(tab, c.name, n) for c in columns}


def records(cls, fields: dict[str, np.ndarray | list]) -> list:
    """One ``cls`` NamedTuple per row, each field taken by its name from ``fields`` (columns of equal length).

    ``tuple.__new__`` over the zipped rows is ``cls._make`` without its per-row Python call (the rows have
    every field by construction): a fifth of the time ``rtkdr run`` spends reading a 26-minute drive.
    """
    columns = [fields[f].tolist() if isinstance(fields[f], np.ndarray) else fields[f] for f in cls._fields]
    return list(map(tuple.__new__, repeat(cls), zip(*columns)))


def read_gnss_csv(path: Path, report: ReadReport, rules: TimeRules = SECONDS) -> list[GnssFix]:
    tab = read_table(path, schema.required_names(schema.GNSS), GNSS_OPTIONAL, report, kind="gnss", rules=rules)
    fields = _si_columns(tab, schema.GNSS)
    lat, lon = fields["lat_deg"], fields["lon_deg"]
    bad = (np.abs(lat) > 90.0) | (np.abs(lon) > 180.0)
    fix = fields["fix"]
    fields["fix"] = np.where(np.isfinite(fix), fix, 1.0).astype(int)  # no fix column: a plain receiver, single
    for i in np.flatnonzero(bad).tolist():
        report.reject(f"{path.name}: latitude/longitude out of range", f"line {tab.lines[i]}")
    report.records["gnss"] -= int(bad.sum())
    keep = ~bad
    return records(GnssFix, {k: v[keep] for k, v in fields.items()})


def read_wheels_csv(path: Path, report: ReadReport, rules: TimeRules = SECONDS) -> list[WheelSpeed | WheelSpeeds | WheelTicks]:
    # find the form from the header first, then read strictly with that form's columns
    header, header_line = read_header(path, ("t_s",))
    if "t_s" not in header:
        raise DriveFormatError(path, f"missing required column 't_s' (header: {', '.join(header)})", line=header_line, column="t_s")
    forms = [name for name, cols in WHEEL_FORMS.items() if all(c in header for c in cols)]
    if not forms:
        raise DriveFormatError(path, f"no wheel columns: need speed_mps, or fl/fr/rl/rr_mps, or fl/fr/rl/rr_ticks (header: {', '.join(header)})",
                               line=header_line)
    form = "ticks" if "ticks" in forms else "four" if "four" in forms else "speed"
    columns = schema.WHEEL_FORMS[form]
    tab = read_table(path, schema.required_names(columns), (schema.REVERSE.name,), report, kind="wheels", rules=rules)
    fields = _si_columns(tab, columns)
    fields["reverse"] = (np.nan_to_num(_opt(tab, schema.REVERSE.name, len(tab))) > 0.5).tolist()
    cls = {"speed": WheelSpeed, "four": WheelSpeeds, "ticks": WheelTicks}[form]
    return records(cls, fields)


def read_yaw_rate_csv(path: Path, report: ReadReport, rules: TimeRules = SECONDS) -> list[YawRate]:
    tab = read_table(path, schema.required_names(schema.YAW_RATE), (), report, kind="yaw_rate", rules=rules)
    return records(YawRate, _si_columns(tab, schema.YAW_RATE))


def read_imu_csv(path: Path, report: ReadReport, rules: TimeRules = SECONDS) -> list[Imu]:
    tab = read_table(path, ("t_s",), IMU_COLUMNS, report, kind="imu", rules=rules)
    present = [c for c in IMU_COLUMNS if c in tab.columns]
    if not present:
        header, header_line = read_header(path, ("t_s",))
        raise DriveFormatError(path, f"no IMU columns (any of {', '.join(IMU_COLUMNS)}; header: {', '.join(header)})", line=header_line)
    return records(Imu, _si_columns(tab, schema.IMU))


def read_reference_csv(path: Path, report: ReadReport, rules: TimeRules = SECONDS) -> Reference:
    # the columns a simulated reference adds (reverse, slope, yaw rate, lane) are read and dropped, not noted as unknown
    unread = [c for c in schema.REFERENCE if not c.read]
    tab = read_table(path, schema.required_names(schema.REFERENCE),
                     schema.optional_names(schema.REFERENCE) + tuple(c.name for c in unread if c.kind != schema.Kind.TEXT),
                     report, text=tuple(c.name for c in unread if c.kind == schema.Kind.TEXT), kind="reference", rules=rules)
    fields = _si_columns(tab, tuple(c for c in schema.REFERENCE if c.read))
    return Reference(**fields)


def read_segments_csv(path: Path, report: ReadReport) -> list[Segment]:
    tab = read_table(path, ("t_start_s", "t_end_s"), (), report, text=("label",), time_column=None, kind="segments")  # schema.SEGMENTS
    if "label" not in tab.text_columns:
        raise DriveFormatError(path, "missing required column 'label'", line=1, column="label")
    out = []
    for t0, t1, label, line in zip(tab["t_start_s"].tolist(), tab["t_end_s"].tolist(), tab.text_columns["label"], tab.lines.tolist()):
        if t1 < t0:
            raise DriveFormatError(path, f"segment ends before it starts ({t1} < {t0})", line=line, column="t_end_s")
        out.append(Segment(t_start_s=t0, t_end_s=t1, label=label))
    return out


def table_file(folder: Path, name: str) -> Path | None:
    """The folder's table ``name`` (e.g. ``gnss.csv``), else the same table as parquet (``gnss.parquet``, what
    ``rtkdr convert --format parquet`` writes), else None."""
    for path in (folder / name, (folder / name).with_suffix(PARQUET_SUFFIX)):
        if path.exists():
            return path
    return None


TABLE_STEMS = ("gnss", "wheels", "yaw_rate", "imu", "reference", "segments")


def misnamed_tables(folder: str | Path) -> list[str]:
    """Notes for files that look like a table under a name the reader does not look for (``yawrate.csv``,
    ``IMU.csv``): they are not read, and without a word the run would just lack that stream."""
    import difflib

    folder = Path(folder)
    if not folder.is_dir():
        return []
    notes = []
    for path in sorted(folder.iterdir()):
        suffix = path.suffix.lower()
        if suffix not in (".csv", PARQUET_SUFFIX) or path.stem in TABLE_STEMS:
            continue
        stem = path.stem.lower().replace("-", "_").replace(" ", "_")
        match = difflib.get_close_matches(stem, TABLE_STEMS, n=1, cutoff=0.8)
        if match and table_file(folder, f"{match[0]}.csv") is None:
            notes.append(f"{path.name} is not read: the {match[0]} table must be named {match[0]}{suffix} (docs/drive_format.md)")
    return notes


GYRO_Z_PROBE = 100  # gyro_z stands in for a missing yaw-rate sensor if finite in the first this many IMU samples


def gyro_z_as_yaw_rate(drive: Drive) -> bool:
    """No yaw-rate sensor, but an IMU with gyro_z: its gyro is the yaw rate (rtkdr.replay.run.merged_samples)."""
    return not drive.yaw_rate and any(math.isfinite(s.gyro_z_rps) for s in drive.imu[:GYRO_Z_PROBE])


def source_notes(drive: Drive) -> list[str]:
    """What a run of the drive assumes about its sources (the same lines in `rtkdr run` and `rtkdr info`)."""
    notes = []
    if gyro_z_as_yaw_rate(drive):
        notes.append("no yaw-rate sensor: the IMU's gyro_z is used as the yaw rate")
    elif not drive.yaw_rate:
        notes.append("no yaw-rate sensor and no IMU gyro_z: the heading is held between GNSS headings (turns are not followed)")
    if not drive.imu:
        notes.append("no IMU: level road assumed (3.1 slope = 0, no mount-angle learning)")
    return notes + misnamed_tables(drive.folder)


def _stamp_unit(t: np.ndarray, path: Path, report: ReadReport, *, stream: schema.Stream, clock) -> int:
    return timescale.time_unit(t, stream, clock, path, report)


def load_drive(folder: str | Path) -> Drive:
    """Read every table of a drive folder; raw logs fill the streams that have no CSV table."""
    with paused_gc():
        return _load_drive(Path(folder))


def _load_drive(folder: Path) -> Drive:
    if not folder.is_dir():
        what = "a file; give the folder that holds it" if folder.is_file() else "no such directory"
        raise DriveFormatError(folder, f"not a drive folder ({what})")
    config = read_drive_toml(folder)
    reports: list[ReadReport] = []
    sources: list[str] = []
    # time stamps in seconds once, here: each table's unit decided from its stamps against the GNSS table's
    # (rtkdr.io.timescale), the reorder window from drive.toml [read] (docs/drive_format.md)
    window_s = float(config.get("read", {}).get("reorder_window_s", REORDER_WINDOW_S))
    clock: timescale.Clock | None = None

    def table(name: str, reader, stream: schema.Stream | None = None):
        path = table_file(folder, name)
        if path is None:
            return None
        name = path.name
        rep = ReadReport(name)
        reports.append(rep)
        sources.append(name)
        if stream is None:
            return reader(path, rep)
        unit = partial(_stamp_unit, stream=stream, clock=clock)
        return reader(path, rep, TimeRules(reorder_window_s=window_s, unit=unit))

    gnss = table("gnss.csv", read_gnss_csv, schema.Stream.GNSS)
    if gnss:
        clock = timescale.Clock(t_first_s=gnss[0].t_s, t_last_s=gnss[-1].t_s, name=table_file(folder, "gnss.csv").name)
    wheels = table("wheels.csv", read_wheels_csv, schema.Stream.WHEELS)
    yaw = table("yaw_rate.csv", read_yaw_rate_csv, schema.Stream.YAW_RATE)
    imu = table("imu.csv", read_imu_csv, schema.Stream.IMU)
    reference = table("reference.csv", read_reference_csv, schema.Stream.REFERENCE)
    segments = table("segments.csv", read_segments_csv) or []
    if gnss is None or wheels is None or yaw is None or imu is None:
        raw = _raw_streams(folder, config)
        if raw is not None:
            gnss = gnss if gnss is not None else (raw.gnss or None)
            wheels = wheels if wheels is not None else (raw.wheels or None)
            yaw = yaw if yaw is not None else (raw.yaw_rate or None)
            imu = imu if imu is not None else (raw.imu or None)
            reports.extend(raw.reports)
            sources.extend(raw.sources)
    drive = Drive(
        name=str(config.get("name", folder.name)),
        folder=folder,
        config=config,
        gnss=gnss or [],
        wheels=wheels or [],
        yaw_rate=yaw or [],
        imu=imu or [],
        reference=reference,
        segments=segments,
        reports=reports,
        sources=sources,
    )
    return _with_conventions(drive, folder)


CONVENTION_KEYS = (("vehicle", "yaw_rate_scale"), ("vehicle", "wheel_speed_scale"), ("imu", "axes"), ("imu", "gyro_z_scale"))


def _with_conventions(drive: Drive, folder: Path) -> Drive:
    """drive.toml's sensor-convention keys (docs/check.md) applied to the streams as read, once, here."""
    if not any(key in drive.config.get(section, {}) for section, key in CONVENTION_KEYS):
        return drive
    from rtkdr.check.transform import Conventions

    try:
        conv = Conventions.from_config(drive.config)
    except ValueError as exc:
        raise DriveFormatError(folder / "drive.toml", f"section [imu]: {exc}", column="axes") from exc
    if conv.yaw_rate_scale == 0.0 or conv.gyro_z_scale == 0.0:
        raise DriveFormatError(folder / "drive.toml", "yaw_rate_scale and gyro_z_scale must not be 0 (-1 flips a sign)")
    return conv.apply(drive)


# every suffix rtkdr.io.rawlogs reads (spelled here so a folder of CSVs never imports the log readers;
# tests/test_io_drive.py checks the two lists agree)
RAW_LOG_SUFFIXES = (".nmea", ".nma", ".ubx", ".pos", ".log", ".txt", ".gps", ".asc", ".blf", ".trc", ".bag", ".db3", ".mcap")


def _raw_streams(folder: Path, config: dict[str, Any]):
    """Raw device logs in the folder (None if there are none)."""
    # the folder and one level down (e.g. raw/), as the raw-log loader searches
    candidates = [p for p in folder.iterdir()] + [q for p in folder.iterdir() if p.is_dir() for q in p.iterdir()]
    logs = sorted(str(p.relative_to(folder)) for p in candidates if p.suffix.lower() in RAW_LOG_SUFFIXES)
    if not logs:
        return None
    try:
        from rtkdr.io import rawlogs
    except ImportError as exc:
        raise DriveFormatError(folder, f"raw logs ({', '.join(logs)}) need the log readers: pip install 'rtkdr[logs]' ({exc})") from exc
    return rawlogs.load_raw_streams(folder, config)

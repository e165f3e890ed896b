"""Write any drive (CSV tables or raw logs) as a normalised drive folder (docs/drive_format.md).

``convert_drive(folder, out, fmt)`` reads the drive as a run does
(:func:`load_drive`) and writes its streams as the format's tables:
``gnss``, ``wheels`` (in the form the data has), ``yaw_rate``, ``imu``,
``reference``, ``segments``, in edge units (deg, deg/s) as the format says,
either as CSV (``fmt="csv"``, readable by :func:`load_drive`) or as Parquet
files with the same columns (``fmt="parquet"``, pyarrow). drive.toml is copied
with a comment saying where the tables came from; LICENSE/README files are
copied too, since the data's licence travels with it.

CSV precision (enough that the tables read back to the same records within
half a unit of the last digit): t_s 6 decimals (1 us), lat/lon 9 (0.1 mm),
speeds, accelerations and rates 6, metres 4.

What a table of the format cannot hold is not written, and counted in the
result with its reason: a record whose required field is missing (e.g. a wheel
speed a reader set nan), a record whose t_s repeats the previous one at 1 us
(the format's t_s increases within a file; load_drive would skip it), wheel
records in a second form beside the one written.
"""

from __future__ import annotations

import csv
import datetime as dt
import math
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w

from rtkdr import __version__
from rtkdr.core.types import WheelSpeed, WheelSpeeds, WheelTicks
from rtkdr.io import schema
from rtkdr.io.drive import Drive, load_drive
from rtkdr.io.outputs import atomic_path

FORMATS: tuple[str, ...] = ("csv", "parquet")
TABLES: tuple[str, ...] = ("gnss", "wheels", "yaw_rate", "imu", "reference", "segments")
from rtkdr.core.units import RAD_TO_DEG as RAD2DEG  # noqa: E402
T_DECIMALS = schema.column(schema.Stream.GNSS, "t_s").decimals
WHEEL_FORM_PRECEDENCE = ("ticks", "four", "speed")  # as read_wheels_csv picks a form when several are present
WHEEL_CLASS = {"speed": WheelSpeed, "four": WheelSpeeds, "ticks": WheelTicks}
COPIED_PREFIXES = ("license", "licence", "copying", "readme")


class ConvertError(ValueError):
    """The conversion cannot be done as asked (output folder, format, missing pyarrow)."""


Column = schema.Column  # columns, units, decimals and required flags: the drive format's table (io/schema.py)


@dataclass(frozen=True)
class NormTable:
    """A normalised table: columns in file order and their values (shape (n,) each)."""

    name: str
    columns: tuple[Column, ...]
    values: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(next(iter(self.values.values()))) if self.values else 0


@dataclass(frozen=True)
class Dropped:
    table: str
    reason: str
    count: int


@dataclass(frozen=True)
class ConvertResult:
    source: Path
    out: Path
    fmt: str
    files: tuple[tuple[str, int], ...]  # (file name, data rows); drive.toml and copied files with 0
    dropped: tuple[Dropped, ...]
    notes: tuple[str, ...]


def _file_values(recs: list, c: Column) -> np.ndarray:
    """Column ``c`` of records (by field name), in the file's unit."""
    v = np.array([getattr(r, c.field) for r in recs], dtype=float)
    return v * RAD2DEG if c.si_factor == schema.DEG else v


def _gnss_table(drive: Drive) -> NormTable:
    cols = schema.GNSS
    return NormTable("gnss", cols, {c.name: _file_values(drive.gnss, c) for c in cols})


def _wheel_tables(drive: Drive) -> tuple[NormTable | None, list[Dropped]]:
    if not drive.wheels:
        return None, []
    present = {form for form, cls in WHEEL_CLASS.items() if any(type(r) is cls for r in drive.wheels)}
    form = next(f for f in WHEEL_FORM_PRECEDENCE if f in present)
    recs = [r for r in drive.wheels if type(r) is WHEEL_CLASS[form]]
    dropped = []
    if len(recs) != len(drive.wheels):
        others = ", ".join(sorted(present - {form}))
        dropped.append(Dropped("wheels", f"wheel records in form {others} (wheels.csv holds one form: {form})", len(drive.wheels) - len(recs)))
    cols = (*schema.WHEEL_FORMS[form], schema.REVERSE)
    vals = {c.name: _file_values(recs, c) for c in cols[:-1]}
    vals["reverse"] = np.array([bool(r.reverse) for r in recs], dtype=bool)
    return NormTable("wheels", cols, vals), dropped


def _yaw_table(drive: Drive) -> NormTable:
    cols = schema.YAW_RATE
    return NormTable("yaw_rate", cols, {c.name: _file_values(drive.yaw_rate, c) for c in cols})


def _imu_table(drive: Drive) -> NormTable:
    vals = {c.name: _file_values(drive.imu, c) for c in schema.IMU}
    # axes the IMU does not have are left out (an empty column says nothing); keep all if none has data
    axes = [c for c in schema.IMU[1:] if np.isfinite(vals[c.name]).any()] or list(schema.IMU[1:])
    cols = (schema.IMU[0], *axes)
    return NormTable("imu", cols, {c.name: vals[c.name] for c in cols})


def _reference_table(drive: Drive) -> NormTable:
    r = drive.reference
    cols = tuple(c for c in schema.REFERENCE if c.read)
    return NormTable("reference", cols, {c.name: np.asarray(getattr(r, c.field), dtype=float) for c in cols})


def _segments_table(drive: Drive) -> NormTable:
    cols = schema.SEGMENTS
    return NormTable("segments", cols, {
        "t_start_s": np.array([s.t_start_s for s in drive.segments], dtype=float),
        "t_end_s": np.array([s.t_end_s for s in drive.segments], dtype=float),
        "label": np.array([s.label for s in drive.segments], dtype=object),
    })


def _drop_unwritable(table: NormTable, dropped: list[Dropped]) -> NormTable:
    """Remove the rows a table of the format cannot hold (counted in ``dropped``)."""
    n = len(table)
    keep = np.ones(n, dtype=bool)
    for c in table.columns:
        if c.required and c.kind == schema.Kind.FLOAT:
            bad = ~np.isfinite(table.values[c.name])
            if bad.any():
                dropped.append(Dropped(table.name, f"missing {c.name} (a required column)", int((bad & keep).sum())))
                keep &= ~bad
    if "t_s" in table.values:
        # the format's t_s increases within a file: a stamp equal to the kept one before it at 1 us cannot be a row
        t = np.round(table.values["t_s"], T_DECIMALS)
        idx = np.nonzero(keep)[0]
        rep = np.zeros(n, dtype=bool)
        rep[idx[1:]] = t[idx[1:]] <= t[idx[:-1]]
        if rep.any():
            dropped.append(Dropped(table.name, "t_s repeats the previous record's at 1 us", int(rep.sum())))
            keep &= ~rep
    if keep.all():
        return table
    return NormTable(table.name, table.columns, {k: v[keep] for k, v in table.values.items()})


def _without_empty_columns(table: NormTable) -> NormTable:
    """Leave out optional numeric columns without a single value (absent = all missing, as the format reads it)."""
    keep = tuple(c for c in table.columns if c.required or c.kind in ("text", "bool") or np.isfinite(table.values[c.name]).any())
    return NormTable(table.name, keep, {c.name: table.values[c.name] for c in keep})


def drive_tables(drive: Drive) -> tuple[dict[str, NormTable], list[Dropped]]:
    """The normalised tables of a drive (only those with rows), and what could not be put in them."""
    dropped: list[Dropped] = []
    tables: dict[str, NormTable] = {}
    wheels, wd = _wheel_tables(drive)
    dropped.extend(wd)
    candidates = (
        _gnss_table(drive) if drive.gnss else None,
        wheels,
        _yaw_table(drive) if drive.yaw_rate else None,
        _imu_table(drive) if drive.imu else None,
        _reference_table(drive) if drive.reference is not None and len(drive.reference.t_s) else None,
        _segments_table(drive) if drive.segments else None,
    )
    for t in candidates:
        if t is not None:
            t = _drop_unwritable(t, dropped)
            if t.name != "imu":  # (imu chose its axes itself: it needs at least one column)
                t = _without_empty_columns(t)
            if len(t):
                tables[t.name] = t
    return tables, dropped


def _cell(v, c: Column) -> str:
    if c.kind == "text":
        return str(v)
    if c.kind == "bool":
        return "1" if v else "0"
    if not math.isfinite(v):
        return ""  # the format's missing value
    if c.kind == "int":
        return str(int(round(v)))
    return f"{v:.{c.decimals}f}"


def write_csv_table(table: NormTable, path: Path, comment: str) -> None:
    cols = table.columns
    columns = [table.values[c.name].tolist() for c in cols]
    with atomic_path(path) as partial, partial.open("w", newline="", encoding="utf-8") as f:  # no truncated table on a full disk
        f.write(f"# {comment}\n")
        w = csv.writer(f, lineterminator="\n")
        w.writerow([c.name for c in cols])
        for row in zip(*columns):
            w.writerow([_cell(v, c) for v, c in zip(row, cols)])


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise ConvertError(f"--format parquet needs pyarrow: pip install 'rtkdr[parquet]' ({exc})") from exc
    return pa, pq


def write_parquet_table(table: NormTable, path: Path, comment: str) -> None:
    pa, pq = _pyarrow()
    arrays = []
    for c in table.columns:
        v = table.values[c.name]
        if c.kind == "text":
            arrays.append(pa.array(v.tolist(), type=pa.string()))
        elif c.kind == "bool":
            arrays.append(pa.array(v.astype(bool), type=pa.bool_()))
        else:
            missing = ~np.isfinite(v)  # null, as the CSV's empty field
            data = np.where(missing, 0, np.round(v)).astype(np.int64) if c.kind == "int" else v
            arrays.append(pa.array(data, type=pa.int64() if c.kind == "int" else pa.float64(), mask=missing))
    schema_meta = {b"rtkdr": comment.encode("utf-8")}
    with atomic_path(path) as partial:
        pq.write_table(pa.Table.from_arrays(arrays, names=[c.name for c in table.columns]).replace_schema_metadata(schema_meta), partial)


def _toml_text(drive: Drive, source: Path, fmt: str) -> str:
    when = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z")
    header = (
        f"# converted by rtkdr {__version__} convert on {when} from {source} ({', '.join(drive.sources) or 'no sources'})\n"
        f"# into normalised {fmt} tables; raw logs were not copied: a [can] or [gnss] table below describes the original recording\n"
    )
    path = source / "drive.toml"
    body = path.read_text(encoding="utf-8") if path.exists() else ""
    # a [can] log = "..." names a file that was not copied: kept as a comment, or the folder stops loading the
    # moment a raw log is added to it (drive.toml's log must exist)
    body = re.sub(r"(?m)^(\s*log\s*=.*)$", r"# not copied by rtkdr convert: \1", body)
    if "name" not in drive.config:
        # the drive's name came from its folder name; keep it, as the output folder has another name
        header += tomli_w.dumps({"name": drive.name})
    return header + body


def _prepare_out(source: Path, out: Path, overwrite: bool) -> None:
    if out.resolve() == source.resolve():
        raise ConvertError(f"{out}: the output folder is the drive folder itself")
    if out.exists() and not out.is_dir():
        raise ConvertError(f"{out}: exists and is not a folder")
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise ConvertError(f"{out}: folder exists and is not empty (--force to write into it)")
        # stale tables of an earlier conversion would be read as part of this drive: remove them (ours by name)
        for name in TABLES:
            for fmt in FORMATS:
                (out / f"{name}.{fmt}").unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)


def convert_drive(folder: str | Path, out: str | Path, fmt: str = "csv", *, overwrite: bool = False) -> ConvertResult:
    """Read ``folder`` with load_drive and write its normalised tables to ``out`` (see module docstring)."""
    folder, out = Path(folder), Path(out)
    if fmt not in FORMATS:
        raise ConvertError(f"unknown format '{fmt}' (one of {', '.join(FORMATS)})")
    drive = load_drive(folder)
    tables, dropped = drive_tables(drive)
    if fmt == "parquet":
        _pyarrow()  # fail before the output folder is touched
    _prepare_out(folder, out, overwrite)
    files: list[tuple[str, int]] = []
    src = ", ".join(drive.sources) or "no sources"
    for name, table in tables.items():
        comment = f"{name} of drive {drive.name}, written by rtkdr {__version__} convert from {folder} ({src})"
        path = out / f"{name}.{fmt}"
        (write_csv_table if fmt == "csv" else write_parquet_table)(table, path, comment)
        files.append((path.name, len(table)))
    with atomic_path(out / "drive.toml") as partial:
        partial.write_text(_toml_text(drive, folder, fmt), encoding="utf-8")
    files.append(("drive.toml", 0))
    for p in sorted(folder.iterdir()):
        if p.is_file() and p.name.lower().startswith(COPIED_PREFIXES):
            with atomic_path(out / p.name) as partial:
                shutil.copy2(p, partial)
            files.append((p.name, 0))
    notes = [f"{n}: no records, no table written" for n in TABLES if n not in tables and n != "segments"]
    notes += [note for r in drive.reports for note in r.notes]
    return ConvertResult(folder, out, fmt, tuple(files), tuple(dropped), tuple(notes))

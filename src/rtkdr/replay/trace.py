"""Replay with a trace: every internal variable at every speed-sensor step, to a file.

A trace has one row per track row (one per speed-sensor step) and holds every
:class:`~rtkdr.core.types.StepOutput` field under its SI name (``yaw_rad``,
``yaw_offset_rps``, ...), the geodetic ``lat_deg``/``lon_deg`` and compass
``heading_deg`` exactly as :func:`rtkdr.replay.run.track_from_steps` computes
them, and two columns about the input stream:

``sample_kind``
    which speed sample made the step: ``wheel_speed`` | ``wheel_speeds`` | ``wheel_ticks``
``gnss_fixes``
    how many GNSS fixes were pushed since the previous step (so the rows where a
    fix arrived can be found without the drive folder)

The file is parquet (pyarrow), or CSV when the path ends in ``.csv``. Both
carry the drive name, the rtkdr version and the full parameters as TOML text:
in the parquet schema metadata, or as a JSON comment on the CSV's first line.
Units are in the column names, and, in parquet, also in each field's metadata.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

import rtkdr
from rtkdr.core import Calibration, Params
from rtkdr.core.types import STEP_FIELDS, GnssPosition, WheelSpeed, WheelSpeeds, WheelTicks
from rtkdr.io.drive import Drive
from rtkdr.io.track import TEXT_COLUMNS as TRACK_TEXT_COLUMNS
from rtkdr.replay.run import RunResult, run_drive

GEODETIC_FIELDS: tuple[str, ...] = ("lat_deg", "lon_deg", "heading_deg")
STREAM_FIELDS: tuple[str, ...] = ("sample_kind", "gnss_fixes")
TRACE_COLUMNS: tuple[str, ...] = STEP_FIELDS + GEODETIC_FIELDS + STREAM_FIELDS
TEXT_FIELDS: frozenset[str] = frozenset({*TRACK_TEXT_COLUMNS, "sample_kind"})
BOOL_FIELDS: frozenset[str] = frozenset({"gnss_trusted", "standstill", "reverse"})
INT_FIELDS: frozenset[str] = frozenset({"gnss_fixes"})

SAMPLE_KINDS: dict[type, str] = {WheelSpeed: "wheel_speed", WheelSpeeds: "wheel_speeds", WheelTicks: "wheel_ticks"}

META_DRIVE = b"rtkdr.drive"
META_VERSION = b"rtkdr.version"
META_PARAMS = b"rtkdr.params_toml"
CSV_MAGIC = "# rtkdr trace "

# unit from the name's suffix, longest first (the package's naming convention)
_UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_mps2", "m/s^2"), ("_mps", "m/s"), ("_rps", "rad/s"), ("_rad", "rad"), ("_deg", "deg"), ("_m", "m"), ("_s", "s"),
)


class TraceError(ValueError):
    """A trace file that cannot be read (not a trace, or missing columns)."""


def column_unit(name: str) -> str:
    """The unit implied by a trace column's name ('' for flags, text, counts and ratios)."""
    for suffix, unit in _UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


def params_toml_text(params: Params) -> str:
    """The full parameters as TOML text (loadable with ``Params.from_toml`` / ``--params``)."""
    import tomli_w

    return "\n".join(tomli_w.dumps({section: body}) for section, body in params.to_dict().items())


def params_from_toml_text(text: str, source: str = "trace") -> Params:
    return Params.from_dict(tomllib.loads(text), source=source)


def _schema():
    import pyarrow as pa

    def typ(name: str):
        if name in TEXT_FIELDS:
            return pa.string()
        if name in BOOL_FIELDS:
            return pa.bool_()
        if name in INT_FIELDS:
            return pa.int32()
        return pa.float64()

    fields = []
    for name in TRACE_COLUMNS:
        unit = column_unit(name)
        fields.append(pa.field(name, typ(name), metadata={b"unit": unit.encode()} if unit else None))
    return pa.schema(fields)


@dataclass(frozen=True)
class Trace:
    """A recorded replay: the columns (a ``pyarrow.Table``) and what produced them."""

    table: Any  # pyarrow.Table with TRACE_COLUMNS (pyarrow is imported lazily)
    drive_name: str
    rtkdr_version: str
    params_toml: str

    def __len__(self) -> int:
        return self.table.num_rows

    @property
    def columns(self) -> list[str]:
        return list(self.table.column_names)

    def column(self, name: str) -> np.ndarray:
        """One column as numpy: float (nan for missing), bool, int or object (text)."""
        if name not in self.table.column_names:
            raise KeyError(f"trace has no column '{name}' (columns: {', '.join(self.table.column_names)})")
        col = self.table.column(name)
        if name in TEXT_FIELDS:
            return np.asarray(col.to_pylist(), dtype=object)
        if name in BOOL_FIELDS:
            return np.asarray(col.to_pylist(), dtype=bool)
        if name in INT_FIELDS:
            return np.asarray(col.to_pylist(), dtype=np.int64)
        return col.to_numpy(zero_copy_only=False).astype(float)

    def params(self) -> Params:
        return params_from_toml_text(self.params_toml, source=f"trace of {self.drive_name}")


def _column_array(values, typ):
    """One trace column as a pyarrow array, built from buffers (``pa.array`` would import pandas)."""
    import pyarrow as pa

    from rtkdr.io import arrow

    if typ == pa.float64():
        return arrow.float_array(np.asarray(values, dtype=float))
    if typ == pa.bool_():
        return arrow.bool_array(np.asarray(values, dtype=bool))
    if typ == pa.int32():
        return arrow.int_array(np.asarray(values, dtype=np.int64)).cast(pa.int32())
    if typ == pa.string() and all(isinstance(v, str) for v in values):
        return arrow.string_array(list(values))
    return pa.array(values, type=typ)


def trace_from_steps(steps: list, kinds: list[str], gnss_counts: list[int], result: RunResult):
    """Build the trace table from the raw StepOutputs and the track made from them."""
    import pyarrow as pa

    schema = _schema()
    track = result.track
    # one transpose (zip) instead of a Python append per field per step
    cols: dict[str, Any] = dict(zip(STEP_FIELDS, zip(*steps))) if steps else {name: () for name in STEP_FIELDS}
    arrays = []
    for f in schema:
        name = f.name
        if name in STEP_FIELDS:
            values: Any = list(cols[name])
        elif name in GEODETIC_FIELDS:
            values = np.asarray(getattr(track, name), dtype=float)
        elif name == "sample_kind":
            values = kinds
        else:
            values = gnss_counts
        arrays.append(_column_array(values, f.type))
    table = pa.Table.from_arrays(arrays, schema=schema)
    return Trace(table, result.drive_name, rtkdr.__version__, params_toml_text(result.params))


def trace_drive(
    drive: Drive,
    params: Params | None = None,
    calibration: Calibration | None = None,
    progress: Callable[[float], None] | None = None,
) -> tuple[RunResult, Trace]:
    """Run the estimator over a drive with :func:`rtkdr.replay.run_drive`, keeping every step and
    which sample produced it (through run_drive's ``on_sample`` hook)."""
    steps: list = []
    kinds: list[str] = []
    gnss_counts: list[int] = []
    pending_fixes = 0

    def record(sample, out) -> None:
        nonlocal pending_fixes
        if out is not None:
            steps.append(out)
            kinds.append(SAMPLE_KINDS.get(type(sample), type(sample).__name__))
            gnss_counts.append(pending_fixes)
            pending_fixes = 0
        elif isinstance(sample, GnssPosition):
            pending_fixes += 1

    result = run_drive(drive, params, calibration, progress, on_sample=record)
    return result, trace_from_steps(steps, kinds, gnss_counts, result)


def _metadata(trace: Trace) -> dict[bytes, bytes]:
    return {META_DRIVE: trace.drive_name.encode(), META_VERSION: trace.rtkdr_version.encode(), META_PARAMS: trace.params_toml.encode()}


def write_trace(trace: Trace, path: str | Path) -> Path:
    """Write the trace: parquet, or CSV (JSON metadata on the first line) when the suffix is .csv."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".csv":
        meta = {"drive": trace.drive_name, "rtkdr_version": trace.rtkdr_version, "params_toml": trace.params_toml}
        with path.open("wb") as f:
            f.write((CSV_MAGIC + json.dumps(meta) + "\n").encode())
            pcsv.write_csv(trace.table, f)
    else:
        table = trace.table.replace_schema_metadata({**(trace.table.schema.metadata or {}), **_metadata(trace)})
        pq.write_table(table, path)
    return path


def read_trace(path: str | Path) -> Trace:
    """Read a trace written by :func:`write_trace` (parquet or CSV)."""
    import pyarrow as pa
    import pyarrow.compute as pcomp
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such trace file")
    if path.suffix.lower() == ".csv":
        with path.open("rb") as f:
            first = f.readline().decode("utf-8", errors="replace")
        if not first.startswith(CSV_MAGIC):
            raise TraceError(f"{path}: not an rtkdr trace (first line should start with '{CSV_MAGIC.strip()}')")
        try:
            meta = json.loads(first[len(CSV_MAGIC):])
        except json.JSONDecodeError as exc:
            raise TraceError(f"{path}: unreadable trace metadata on line 1: {exc}") from exc
        schema = _schema()
        table = pcsv.read_csv(
            path,
            read_options=pcsv.ReadOptions(skip_rows=1),
            convert_options=pcsv.ConvertOptions(column_types=schema, strings_can_be_null=False),
        )
        missing = [n for n in TRACE_COLUMNS if n not in table.column_names]
        if missing:
            raise TraceError(f"{path}: trace columns missing: {', '.join(missing)}")
        # CSV has no NaN literal pyarrow keeps: 'nan' reads as null, so put NaN back in float columns
        arrays = []
        for f in schema:
            col = table.column(f.name)
            if pa.types.is_floating(f.type):
                col = pcomp.fill_null(col, math.nan)
            arrays.append(col)
        table = pa.Table.from_arrays(arrays, schema=schema)
        return Trace(table, str(meta.get("drive", "")), str(meta.get("rtkdr_version", "")), str(meta.get("params_toml", "")))
    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises ArrowInvalid/OSError variants for non-parquet files
        raise TraceError(f"{path}: not a parquet trace: {exc}") from exc
    meta = table.schema.metadata or {}
    if META_PARAMS not in meta:
        raise TraceError(f"{path}: parquet file without rtkdr trace metadata")
    return Trace(table, meta.get(META_DRIVE, b"").decode(), meta.get(META_VERSION, b"").decode(), meta[META_PARAMS].decode())

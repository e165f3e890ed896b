"""The fused track (docs/drive_format.md "The fused track"): columns, CSV writer and reader.

In memory a :class:`Track` holds one numpy array per column, SI inside except
the geodetic ``lat_deg``/``lon_deg`` and the compass ``heading_deg``, which
the file also uses. The CSV adds the diagnostics in edge units (degrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rtkdr.io import csv_cells, schema
from rtkdr.io.csv_cells import format_column  # noqa: F401 (the reference formatting, re-exported)
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.tables import read_table

from rtkdr.core.units import RAD_TO_DEG as RAD2DEG  # noqa: E402

# (csv column, Track attribute, factor from SI to the file's unit), from the schema table; None factor: text or bool
NUMERIC_COLUMNS: tuple[tuple[str, str, float], ...] = tuple(
    (c.name, c.field, RAD2DEG if c.si_factor == schema.DEG else 1.0) for c in schema.TRACK if c.kind == schema.Kind.FLOAT
)
FLAG_COLUMNS: tuple[str, ...] = tuple(c.name for c in schema.TRACK if c.kind == schema.Kind.BOOL)
TEXT_COLUMNS: tuple[str, ...] = tuple(c.name for c in schema.TRACK if c.kind == schema.Kind.TEXT)
CSV_ORDER: tuple[str, ...] = tuple(c.name for c in schema.TRACK)
REQUIRED = schema.required_names(schema.TRACK)
INJECTED_FAULTS_PREFIX = "# injected faults: "  # header comment: the --fault specs, joined by FAULT_SEPARATOR
FAULT_SEPARATOR = " | "
DEFAULT_FLOAT_FORMAT = "%.4f"
FLOAT_FORMAT = {c.name: c.float_format for c in schema.TRACK if c.kind == schema.Kind.FLOAT and c.float_format != DEFAULT_FLOAT_FORMAT}


@dataclass(frozen=True)
class Track:
    """A fused (or any) track: arrays of shape (n,). Missing positions are nan."""

    t_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    heading_deg: np.ndarray
    h_std_m: np.ndarray
    mode: np.ndarray
    status: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    speed_mps: np.ndarray
    slope_rad: np.ndarray
    yaw_offset_rps: np.ndarray
    mount_pitch_rad: np.ndarray
    wheel_scale: np.ndarray
    validation_error_m: np.ndarray
    gnss_trusted: np.ndarray
    gnss_reject_reason: np.ndarray
    heading_std_rad: np.ndarray
    correction_m: np.ndarray
    standstill: np.ndarray
    reverse: np.ndarray
    faults: np.ndarray  # active fault flags per row, joined by ";" ("" none; docs/faults.md)
    # the --fault specs the drive was run with (rtkdr run --fault), so eval can fault its baseline the same way
    injected_faults: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.t_s)

    @classmethod
    def minimal(cls, t_s, lat_deg, lon_deg, h_std_m=None, heading_deg=None, mode=None) -> "Track":
        """A track with just positions (e.g. the RTK-only baseline); other columns nan/empty."""
        n = len(t_s)
        nan = np.full(n, math.nan)
        empty = np.full(n, "", dtype=object)
        values = {c.field: nan for c in schema.TRACK if c.kind == schema.Kind.FLOAT}
        values.update({c.field: np.zeros(n, bool) for c in schema.TRACK if c.kind == schema.Kind.BOOL})
        values.update({c.field: empty for c in schema.TRACK if c.kind == schema.Kind.TEXT})
        values.update(t_s=np.asarray(t_s, float), lat_deg=np.asarray(lat_deg, float), lon_deg=np.asarray(lon_deg, float))
        if heading_deg is not None:
            values["heading_deg"] = np.asarray(heading_deg, float)
        if h_std_m is not None:
            values["h_std_m"] = np.asarray(h_std_m, float)
        if mode is not None:
            values["mode"] = np.asarray(mode, dtype=object)
        return cls(**values)


def write_track_csv(track: Track, path: str | Path) -> None:
    """Write the track as CSV: required columns first, then the diagnostics (degrees at the edge).

    Column at a time into byte cells, the rows packed in numpy (:mod:`rtkdr.io.csv_cells`); the bytes
    are Python's ``%`` formatting of every cell (tests/test_columnar_io.py).
    """
    path = Path(path)
    factors = {name: (attr, f) for name, attr, f in NUMERIC_COLUMNS}
    cols: list[csv_cells.Cells] = []
    for name in CSV_ORDER:
        if name in factors:
            attr, f = factors[name]
            values = np.asarray(getattr(track, attr), dtype=float) * f
            cols.append(csv_cells.fixed(values, FLOAT_FORMAT.get(name, DEFAULT_FLOAT_FORMAT)))
        elif name in FLAG_COLUMNS:
            cols.append(csv_cells.flags(getattr(track, name)))
        else:
            cols.append(csv_cells.texts(getattr(track, name).tolist()))
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as f:
        f.write(b"# rtkdr fused track; heading_deg true compass [0, 360); h_std_m 1-sigma horizontal; mode: init|gnss|blend|dr\n")
        if track.injected_faults:
            f.write((INJECTED_FAULTS_PREFIX + FAULT_SEPARATOR.join(track.injected_faults) + "\n").encode("utf-8"))
        f.write((",".join(CSV_ORDER) + "\n").encode("utf-8"))
        if len(track):
            f.write(csv_cells.pack(cols))


def read_track_csv(path: str | Path, report: ReadReport | None = None) -> Track:
    """Read a track CSV (ours, or any CSV with at least t_s, lat_deg, lon_deg)."""
    path = Path(path)
    report = report if report is not None else ReadReport(path.name)
    optional = tuple(c for c in CSV_ORDER if c not in REQUIRED and c not in TEXT_COLUMNS)
    # positions may be empty (mode init): read them as optional and require only t_s
    tab = read_table(path, ("t_s",), optional + ("lat_deg", "lon_deg"), report, text=TEXT_COLUMNS, kind="track")
    for col in REQUIRED:
        if col not in tab.columns:
            raise DriveFormatError(path, f"missing required column '{col}'", line=1, column=col)
    n = len(tab)
    values = {}
    for name, attr, f in NUMERIC_COLUMNS:
        values[attr] = tab[name] / f if name in tab.columns else np.full(n, math.nan)
    for name in FLAG_COLUMNS:
        values[name] = (np.nan_to_num(tab[name]) > 0.5) if name in tab.columns else np.zeros(n, bool)
    for name in TEXT_COLUMNS:
        values[name] = np.asarray(tab.text_columns.get(name, [""] * n), dtype=object)
    return Track(**values, injected_faults=read_injected_faults(path))


def read_injected_faults(path: Path) -> tuple[str, ...]:
    """The --fault specs from the track's header comments (empty: none recorded)."""
    with path.open(encoding="utf-8", errors="replace") as f:
        for line in f:
            if not line.startswith("#"):
                break
            if line.startswith(INJECTED_FAULTS_PREFIX):
                return tuple(s.strip() for s in line[len(INJECTED_FAULTS_PREFIX):].split(FAULT_SEPARATOR.strip()) if s.strip())
    return ()

"""Write a :class:`~rtkdr.sim.drive.SimDrive` as a drive folder (docs/drive_format.md).

Files: the CSV tables, drive.toml, truth_sensors.json, lanes.geojson. Output
is byte-for-byte deterministic: fixed column order and number formats, a
missing value (nan) is an empty field, JSON keys in insertion order.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import tomli_w

from rtkdr.io import schema
from rtkdr.sim.drive import SimDrive
from rtkdr.sim.sensors import Table


def _column_text(values: np.ndarray, fmt: str) -> np.ndarray:
    if fmt == "%s":
        return np.asarray(values, dtype=object).astype(str)
    arr = np.asarray(values)
    text = np.char.mod(fmt, arr)
    if arr.dtype.kind == "f":
        text = np.where(np.isfinite(arr), text, "")
    return text


def write_table(table: Table, folder: Path) -> Path:
    """One CSV: optional ``# comment`` line, header, rows (comma-separated, '\\n' line ends).

    A column the drive format knows is written at the simulated sensor's resolution, capped by the
    format's decimals (io/schema.py capped_format); the simulator's extra columns in its own format."""
    path = folder / table.name
    names = list(table.columns)
    stream = table.name.removesuffix(".csv")
    formats = dict(table.formats)
    if stream in schema.STREAMS.keys():
        # the sensors' own resolution, capped by the drive format's decimals (io/schema.py)
        formats = {n: schema.capped_format(stream, n, table.formats.get(n)) for n in names}
    texts = [_column_text(table.columns[n], formats[n]) for n in names]
    lines = []
    if table.comment:
        lines.append(f"# {table.comment}")
    lines.append(",".join(names))
    if texts and len(texts[0]):
        rows = texts[0].astype(object)
        for col in texts[1:]:
            rows = rows + "," + col.astype(object)
        lines.extend(rows.tolist())
    _write_text(path, "\n".join(lines) + "\n")
    return path


def _write_text(path: Path, text: str) -> None:
    """All or nothing (rtkdr.io.outputs.atomic_path): a disk that fills up leaves no truncated table behind."""
    from rtkdr.io.outputs import atomic_path

    with atomic_path(path) as partial:
        partial.write_text(text, encoding="utf-8")


def write_drive(sim: SimDrive, folder: str | Path) -> Path:
    """Write ``sim`` into ``folder`` (created if needed); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for table in sim.tables.values():
        write_table(table, folder)
    _write_text(folder / "drive.toml", tomli_w.dumps(sim.drive_toml))
    _write_text(folder / "truth_sensors.json", json.dumps(sim.truth_sensors, indent=2, allow_nan=False) + "\n")
    _write_text(folder / "lanes.geojson", json.dumps(sim.lanes, separators=(",", ":")) + "\n")
    return folder

"""Strict reader for the drive folder's CSV tables (docs/drive_format.md).

``read_table`` returns named float columns. Fatal problems raise
:class:`DriveFormatError` with file, line and column: a missing required
column, a number that does not parse, time going backwards. Recoverable ones
skip the row and are counted in the :class:`ReadReport`: an empty or NaN
required field, a non-finite value, a duplicate row, a repeated time stamp.
Optional fields may be empty (missing value = nan).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rtkdr.io.errors import DriveFormatError, ReadReport

TIME_COLUMN = "t_s"


@dataclass(frozen=True)
class Table:
    """Float columns of one CSV table (shape (n,) each) and the source line of each row."""

    path: Path
    columns: dict[str, np.ndarray]
    lines: np.ndarray
    text_columns: dict[str, list[str]]

    def __len__(self) -> int:
        return len(self.lines)

    def has(self, name: str) -> bool:
        return name in self.columns or name in self.text_columns

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]


def read_table(
    path: str | Path,
    required: tuple[str, ...],
    optional: tuple[str, ...] = (),
    report: ReadReport | None = None,
    *,
    text: tuple[str, ...] = (),
    time_column: str | None = TIME_COLUMN,
    kind: str = "rows",
) -> Table:
    """Read a CSV table with ``#`` comment lines and a header row.

    required: columns that must exist and be finite in a row for it to be kept;
    optional: columns read when present (empty -> nan); text: string columns.
    Columns not listed are ignored (and noted once in the report).
    """
    path = Path(path)
    report = report if report is not None else ReadReport(path.name)
    try:
        handle = path.open(newline="", encoding="utf-8")
    except OSError as exc:
        raise DriveFormatError(path, f"cannot open: {exc.strerror}") from exc
    with handle:
        rows = csv.reader(handle)
        header: list[str] | None = None
        values: dict[str, list[float]] = {}
        texts: dict[str, list[str]] = {}
        lines: list[int] = []
        idx: dict[str, int] = {}
        last_t = -math.inf
        last_row: list[str] | None = None
        try:
            for line_no, row in enumerate(rows, start=1):
                if not row or (row[0].lstrip().startswith("#")) or all(not c.strip() for c in row):
                    continue
                if header is None:
                    header = [c.strip() for c in row]
                    for name in required:
                        if name not in header:
                            raise DriveFormatError(path, f"missing required column '{name}' (header: {', '.join(header)})", line=line_no, column=name)
                    wanted = [c for c in (*required, *optional) if c in header]
                    idx = {c: header.index(c) for c in (*wanted, *[t for t in text if t in header])}
                    values = {c: [] for c in wanted}
                    texts = {c: [] for c in text if c in header}
                    unknown = [c for c in header if c not in idx]
                    if unknown:
                        report.note(f"{path.name}: ignored columns {', '.join(unknown)}")
                    continue
                if len(row) != len(header):
                    report.reject(f"{path.name}: wrong number of fields", f"line {line_no}")
                    continue
                if row == last_row:
                    report.reject(f"{path.name}: duplicate row", f"line {line_no}")
                    continue
                parsed: dict[str, float] = {}
                skip = None
                for name in values:
                    cell = row[idx[name]].strip()
                    if cell == "":
                        v = math.nan
                    else:
                        try:
                            v = float(cell)
                        except ValueError:
                            raise DriveFormatError(path, f"not a number: '{cell}'", line=line_no, column=name) from None
                    if name in required and not math.isfinite(v):
                        skip = f"{path.name}: {'empty' if cell == '' else 'nan/inf'} required field '{name}'"
                        break
                    parsed[name] = v
                if skip:
                    report.reject(skip, f"line {line_no}")
                    continue
                if time_column is not None:
                    t = parsed[time_column]
                    if t < last_t:
                        raise DriveFormatError(path, f"time goes backwards: {t!r} after {last_t!r}", line=line_no, column=time_column)
                    if t == last_t:
                        report.reject(f"{path.name}: repeated time stamp", f"line {line_no}")
                        continue
                    last_t = t
                last_row = row
                for name, v in parsed.items():
                    values[name].append(v)
                for name in texts:
                    texts[name].append(row[idx[name]].strip())
                lines.append(line_no)
        except csv.Error as exc:
            raise DriveFormatError(path, f"CSV syntax: {exc}", line=rows.line_num) from exc
        except UnicodeDecodeError as exc:
            raise DriveFormatError(path, f"not UTF-8 text: {exc.reason}") from exc
    if header is None:
        raise DriveFormatError(path, "empty file: no header row")
    report.accept(kind, len(lines))
    return Table(path, {k: np.asarray(v, dtype=float) for k, v in values.items()}, np.asarray(lines, dtype=int), texts)

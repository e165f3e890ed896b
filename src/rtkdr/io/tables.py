"""Strict reader for the drive folder's CSV tables (docs/drive_format.md).

``read_table`` returns named float columns. Fatal problems raise
:class:`DriveFormatError` with file, line and column: a missing required
column, a number that does not parse, time going backwards by the reorder
window or more. Recoverable ones skip the row and are counted in the
:class:`ReadReport`: an empty or NaN required field, a non-finite value, a
duplicate row, a repeated time stamp. Untidy ones a real logger makes are
mended, counted as fixed and said in a note: a sample less than the reorder
window (:data:`REORDER_WINDOW_S`) late is sorted into place; a semicolon- or
tab-separated file is read as such (its decimal commas as decimal points);
stamps in ms/us/ns are put in seconds when the loader's rule
(:mod:`rtkdr.io.timescale`, passed in :class:`TimeRules`) says so. The time
column is put in order by :mod:`rtkdr.io.table_time`, the separator and the
decimal mark read by :mod:`rtkdr.io.csv_dialect`. Optional fields may be
empty (missing value = nan).

Two paths, one behaviour: a clean file (one row per line, no comment, blank,
quoted or non-ASCII line after the header, every required value finite, time
never repeated) is parsed column by column with ``pyarrow.csv``; any file
the fast path cannot vouch for -- and every file when pyarrow is not installed,
or a small one (under ``FAST_MIN_BYTES``) while pyarrow is not loaded yet --
goes through the row-by-row reader, which finds the bad line exactly and
raises or counts as described above. Both give bit-identical columns (both
parse decimal text with correct rounding; tests/test_columnar_io.py). A
``.parquet`` table (``rtkdr convert --format parquet``) is read by
:mod:`rtkdr.io.parquet_tables` under the same contract.
"""

from __future__ import annotations

import csv
import gc
import math
import re
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rtkdr.io.csv_dialect import SEPARATORS, DecimalMarks, missing_column, not_utf8, open_csv, separator
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.parquet_tables import PARQUET_SUFFIX, read_parquet_header, read_parquet_table
from rtkdr.io.table_time import REORDER_WINDOW_S, SECONDS, TimeRules, in_time_order

__all__ = ["REORDER_WINDOW_S", "SECONDS", "TIME_COLUMN", "Table", "TimeRules", "in_time_order", "paused_gc", "read_header",
           "read_table", "separator"]

TIME_COLUMN = "t_s"

@contextmanager
def paused_gc():
    """Cyclic garbage collection off while millions of acyclic records are made (restored after).

    Every 700 new tuples the collector walks the young ones, and the lists that keep them alive push
    them into the older generations, which it walks again: a third of loading a drive, a tenth of a
    replay. Records hold no cycles, so nothing is left uncollected for long.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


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
    rules: TimeRules = SECONDS,
) -> Table:
    """Read a CSV table with ``#`` comment lines and a header row.

    required: columns that must exist and be finite in a row for it to be kept;
    optional: columns read when present (empty -> nan); text: string columns.
    Columns not listed are ignored (and noted once in the report). The rows come
    in time order, ``time_column`` in seconds (``rules``).
    """
    path = Path(path)
    report = report if report is not None else ReadReport(path.name)
    if path.suffix == PARQUET_SUFFIX:
        return read_parquet_table(path, required, optional, report, text, time_column, kind, rules)
    sep = separator(path, required)
    if sep != ",":
        report.note(f"{path.name}: {SEPARATORS[sep]}-separated (the format's separator is the comma): read as such")
    fast = _read_fast(path, required, optional, text, time_column, sep) if _worth_pyarrow(path) else None
    if fast is not None:
        table, unknown = fast
        if unknown:
            report.note(f"{path.name}: ignored columns {', '.join(unknown)}")
        if time_column is not None:
            table = in_time_order(table, time_column, report, rules)
        report.accept(kind, len(table))
        return table
    return _read_rows(path, required, optional, report, text, time_column, kind, sep=sep, rules=rules)


def read_header(path: str | Path, required: tuple[str, ...] = ()) -> tuple[list[str], int]:
    """The stripped header row of a CSV table (comment and blank lines before it skipped) and its line."""
    path = Path(path)
    if path.suffix == PARQUET_SUFFIX:
        return read_parquet_header(path), 1
    sep = separator(path, required)
    handle = open_csv(path)
    with handle:
        rows = csv.reader(handle, delimiter=sep)
        try:
            for line_no, row in enumerate(rows, start=1):
                if not row or (row[0].lstrip().startswith("#")) or all(not c.strip() for c in row):
                    continue
                return [c.strip() for c in row], line_no
        except csv.Error as exc:
            raise DriveFormatError(path, f"CSV syntax: {exc}", line=rows.line_num) from exc
        except UnicodeDecodeError as exc:
            raise not_utf8(path, exc) from exc
    raise DriveFormatError(path, "empty file: no header row")


# Importing pyarrow.csv costs ~45 ms (after numpy), the row reader ~4 us a row: below ~10,000 rows
# (a few hundred KiB) the row reader is done first, unless pyarrow is loaded already.
FAST_MIN_BYTES = 256 * 1024


def _worth_pyarrow(path: Path) -> bool:
    if "pyarrow.csv" in sys.modules:
        return True
    try:
        return path.stat().st_size >= FAST_MIN_BYTES
    except OSError:
        return False  # the row reader words the error


# A data line the fast path accepts starts with a number's first character; anything else (a comment,
# a blank or whitespace line, a quote, a text first column) is left to the row reader.
_ODD_LINE = re.compile(rb"\n[^0-9+\-.]")


def _read_fast(path: Path, required, optional, text, time_column, sep: str = ",") -> tuple[Table, list[str]] | None:
    """The columnar read of a clean file in file order, or None when the row reader must decide (or pyarrow is
    absent). Time order is the caller's (:func:`in_time_order`), as for the row reader."""
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:
        return None
    try:
        data = path.read_bytes()
    except OSError:
        return None  # the row reader words the error
    if not data.isascii() or b'"' in data or b"\x00" in data or data.count(b"\r") != data.count(b"\r\n"):
        return None
    # the prefix: comment and blank lines, then the header row (no quotes anywhere, so one row = one line)
    pos, line_no, header = 0, 0, None
    while pos < len(data):
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end + 1
        line_no += 1
        cells = data[pos:end].decode("ascii").rstrip("\r\n").split(sep)
        pos = end
        if not (cells[0].lstrip().startswith("#") or all(not c.strip() for c in cells)):
            header = [c.strip() for c in cells]
            break
    if header is None or len(set(header)) != len(header) or any(name not in header for name in required):
        return None
    body = data[pos:]
    if not body or _ODD_LINE.search(body) or body[:1] not in b"0123456789+-.":
        return None
    wanted = [c for c in (*required, *optional) if c in header]
    texts = [t for t in text if t in header]
    types = {c: pa.float64() for c in wanted}
    types.update({c: pa.string() for c in texts})
    try:
        tab = pacsv.read_csv(
            pa.py_buffer(body),
            read_options=pacsv.ReadOptions(column_names=header, use_threads=False),
            parse_options=pacsv.ParseOptions(delimiter=sep, newlines_in_values=False, ignore_empty_lines=False),
            convert_options=pacsv.ConvertOptions(
                column_types=types, include_columns=[*wanted, *texts], null_values=[""],
                strings_can_be_null=False, quoted_strings_can_be_null=False,
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        return None
    n = tab.num_rows
    from rtkdr.io.arrow import floats

    columns = {c: floats(tab.column(c)) for c in wanted}
    if any(not np.isfinite(columns[c]).all() for c in required):
        return None  # an empty or nan required field: the row reader counts it per line
    if wanted and n > 1:
        if time_column is not None:
            t = columns[time_column]
            if not np.isfinite(t).all() or (not (np.diff(t) > 0.0).all() and (np.diff(np.sort(t)) == 0.0).any()):
                return None  # a repeated stamp or a duplicate row: the row reader tells them apart
        else:
            same = np.ones(n - 1, dtype=bool)
            for c in wanted:
                v = columns[c]
                same &= (v[1:] == v[:-1]) | (np.isnan(v[1:]) & np.isnan(v[:-1]))
            if same.any():
                return None  # maybe a duplicate row
    text_columns = {c: [v.strip() for v in tab.column(c).to_pylist()] for c in texts}
    lines = np.arange(line_no + 1, line_no + 1 + n, dtype=int)
    unknown = [c for c in header if c not in wanted and c not in texts]
    return Table(path, columns, lines, text_columns), unknown


def _read_rows(path: Path, required, optional, report: ReadReport, text, time_column, kind: str, *,
               sep: str | None = None, rules: TimeRules = SECONDS) -> Table:
    """The row-by-row reader: the reference behaviour, and the path that locates every problem."""
    sep = separator(path, required) if sep is None else sep
    marks = DecimalMarks(path, report) if sep != "," else None  # a semicolon or tab file may write 1,5 for 1.5
    handle = open_csv(path)
    with handle:
        rows = csv.reader(handle, delimiter=sep)
        header: list[str] | None = None
        values: dict[str, list[float]] = {}
        texts: dict[str, list[str]] = {}
        lines: list[int] = []
        idx: dict[str, int] = {}
        last_row: list[str] | None = None
        try:
            for line_no, row in enumerate(rows, start=1):
                if not row or (row[0].lstrip().startswith("#")) or all(not c.strip() for c in row):
                    continue
                if header is None:
                    header = [c.strip() for c in row]
                    for name in required:
                        if name not in header:
                            raise missing_column(path, name, header, line_no)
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
                            v = marks.comma(cell, line_no, name) if marks is not None else None
                            if v is None:
                                raise DriveFormatError(path, f"not a number: '{cell}'", line=line_no, column=name) from None
                        else:
                            if marks is not None and "." in cell:
                                marks.point(cell, line_no, name)
                    if name in required and not math.isfinite(v):
                        skip = f"{path.name}: {'empty' if cell == '' else 'nan/inf'} required field '{name}'"
                        break
                    parsed[name] = v
                if skip:
                    report.reject(skip, f"line {line_no}")
                    continue
                last_row = row
                for name, v in parsed.items():
                    values[name].append(v)
                for name in texts:
                    texts[name].append(row[idx[name]].strip())
                lines.append(line_no)
        except csv.Error as exc:
            raise DriveFormatError(path, f"CSV syntax: {exc}", line=rows.line_num) from exc
        except UnicodeDecodeError as exc:
            raise not_utf8(path, exc) from exc
    if header is None:
        raise DriveFormatError(path, "empty file: no header row")
    if marks is not None:
        marks.say(SEPARATORS[sep])
    table = Table(path, {k: np.asarray(v, dtype=float) for k, v in values.items()}, np.asarray(lines, dtype=int), texts)
    if time_column is not None:
        table = in_time_order(table, time_column, report, rules)
    report.accept(kind, len(table))
    return table

"""The drive folder's tables as parquet (what ``rtkdr convert --format parquet`` writes), read like the CSVs.

Same contract as :func:`rtkdr.io.tables.read_table`: a missing required column, a column that is not
numeric and time going backwards (by the reorder window or more) raise :class:`DriveFormatError` naming
the file, the column and the row; an empty or non-finite required value, a repeated time stamp and a
duplicate row are skipped and counted in the :class:`ReadReport` (examples by row: parquet has no lines);
a slightly late row is sorted into place and stamps in ms/us/ns put in seconds, both by the CSV reader's
own function (:func:`rtkdr.io.tables.in_time_order`); unknown columns are noted.
Needs pyarrow (the ``parquet`` extra).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rtkdr.io.errors import DriveFormatError, ReadReport

PARQUET_SUFFIX = ".parquet"


def _open(path: Path):
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise DriveFormatError(path, "a parquet table needs pyarrow: pip install 'rtkdr[parquet]' "
                                     "(or write the folder as CSV: rtkdr convert --format csv)") from None
    try:
        return pq.read_table(path)
    except OSError as exc:
        raise DriveFormatError(path, f"cannot read as parquet: {exc}") from exc
    except Exception as exc:  # pyarrow's ArrowInvalid and friends: not a parquet file
        raise DriveFormatError(path, f"not a parquet table: {exc}") from exc


def read_parquet_header(path: Path) -> list[str]:
    """The column names of a parquet table."""
    return list(_open(path).column_names)


def _float_column(path: Path, tab, name: str) -> np.ndarray:
    import pyarrow as pa

    from rtkdr.io.arrow import floats

    column = tab.column(name)
    if not (pa.types.is_floating(column.type) or pa.types.is_integer(column.type) or pa.types.is_boolean(column.type)
            or pa.types.is_null(column.type)):
        raise DriveFormatError(path, f"column '{name}' is not numeric (parquet type {column.type})", column=name)
    return floats(column.cast(pa.float64()))


def _skip(report: ReadReport, path: Path, reason: str, rows: np.ndarray) -> None:
    for i in rows.tolist():
        report.reject(f"{path.name}: {reason}", f"row {i + 1}")


def read_parquet_table(path: Path, required: tuple[str, ...], optional: tuple[str, ...], report: ReadReport,
                       text: tuple[str, ...], time_column: str | None, kind: str, rules=None):
    """The parquet twin of ``read_table``: a :class:`rtkdr.io.tables.Table` whose ``lines`` are row numbers (1-based)."""
    from rtkdr.io.tables import SECONDS, Table, in_time_order

    tab = _open(path)
    header = list(tab.column_names)
    for name in required:
        if name not in header:
            raise DriveFormatError(path, f"missing required column '{name}' (columns: {', '.join(header)})", column=name)
    wanted = [c for c in (*required, *optional) if c in header]
    texts = [c for c in text if c in header]
    unknown = [c for c in header if c not in wanted and c not in texts]
    if unknown:
        report.note(f"{path.name}: ignored columns {', '.join(unknown)}")
    n = tab.num_rows
    columns = {c: _float_column(path, tab, c) for c in wanted}
    keep = np.ones(n, dtype=bool)
    for name in required:
        bad = keep & ~np.isfinite(columns[name])
        _skip(report, path, f"empty or nan/inf required field '{name}'", np.flatnonzero(bad))
        keep &= ~bad
    rows = np.flatnonzero(keep)
    if len(rows) > 1:
        same = np.ones(len(rows) - 1, dtype=bool)  # a row equal to the one before it in every column read
        for c in wanted:
            v = columns[c][rows]
            same &= (v[1:] == v[:-1]) | (np.isnan(v[1:]) & np.isnan(v[:-1]))
        _skip(report, path, "duplicate row", rows[1:][same])
        keep[rows[1:][same]] = False
    kept = np.flatnonzero(keep)
    text_columns = {}
    for c in texts:
        values = tab.column(c).to_pylist()
        text_columns[c] = [str(values[i]).strip() if values[i] is not None else "" for i in kept.tolist()]
    table = Table(path, {c: v[kept] for c, v in columns.items()}, kept + 1, text_columns)
    if time_column is not None:  # repeated stamps, late rows, backwards steps and the unit: as the CSV reader
        table = in_time_order(table, time_column, report, rules if rules is not None else SECONDS, rows_named=True)
    report.accept(kind, len(table))
    return table

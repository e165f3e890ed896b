"""A table's time column put in order, the same for every reader (CSV rows, pyarrow, parquet).

A CAN logger's buffering writes a sample a few ms after a later one; a logger may stamp in ms. The
readers hand their rows in file order to :func:`in_time_order`, which puts the stamps in seconds (the
unit from the loader's rule, :mod:`rtkdr.io.timescale`), sorts a slightly late row into place
(counted as fixed, and a note), skips a row whose stamp an earlier row has (counted) and raises for
time going backwards by the reorder window or more (docs/drive_format.md "Untidy tables").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rtkdr.io.errors import DriveFormatError, ReadReport

if TYPE_CHECKING:
    from rtkdr.io.tables import Table

REORDER_WINDOW_S = 0.5
"""A sample less than this late [s] (behind the latest stamp before it) is sorted into place; one this late
or more is time going backwards, fatal. A CAN logger's buffering reorders frames by a few ms to ~100 ms;
half a second is the estimator's own line between an out-of-order sample and a clock jumping back
(``dr.time_jump_s``). drive.toml ``[read] reorder_window_s`` sets another (0: any backwards step is fatal)."""


@dataclass(frozen=True)
class TimeRules:
    """How a table's time column is put in order: the reorder window [s], and the rule giving the stamps'
    unit (how many make a second, from the stamps, the file and the report; None: seconds)."""

    reorder_window_s: float = REORDER_WINDOW_S
    unit: Callable[[np.ndarray, Path, ReadReport], int] | None = None


SECONDS = TimeRules()


def in_time_order(table: Table, time_column: str, report: ReadReport, rules: TimeRules = SECONDS, rows_named: bool = False) -> Table:
    """``table`` (rows in file order) in time order with ``time_column`` in seconds, the same for every path
    (CSV rows, pyarrow, parquet): the unit from ``rules.unit``; a row whose stamp an earlier row has is skipped
    (counted); one less than the reorder window late is sorted into place (counted as fixed, and a note);
    one the window late or more is time going backwards (DriveFormatError naming its line, or row)."""
    t = table.columns[time_column]
    path = table.path
    per_s = rules.unit(t, path, report) if rules.unit is not None and len(t) else 1
    order = None
    if len(t) > 1 and not (np.diff(t) > 0.0).all():
        order = _time_order(t, table.lines, path, time_column, report, rules.reorder_window_s, per_s, rows_named)
    columns, lines, texts = table.columns, table.lines, table.text_columns
    if order is not None:
        columns = {k: v[order] for k, v in columns.items()}
        lines = lines[order]
        texts = {k: [v[i] for i in order.tolist()] for k, v in texts.items()}
    if per_s != 1:
        columns = {**columns, time_column: columns[time_column] / per_s}
    return replace(table, columns=columns, lines=lines, text_columns=texts)


def _time_order(t: np.ndarray, lines: np.ndarray, path: Path, time_column: str, report: ReadReport, window_s: float, per_s: int,
                rows_named: bool) -> np.ndarray:
    """The indices of the rows to keep, in time order (see :func:`in_time_order`)."""
    latest = np.maximum.accumulate(t)[:-1]  # the latest stamp before each row from the second on
    late_by = latest - t[1:]
    too_late = np.flatnonzero(late_by >= window_s * per_s)
    label = "row" if rows_named else "line"
    if too_late.size:
        i = int(too_late[0]) + 1
        back = f"{float(t[i])!r} after {float(latest[i - 1])!r} ({late_by[i - 1] / per_s:.6g} s back; a sample less late than " \
               f"the reorder window, {window_s:g} s (drive.toml [read] reorder_window_s), is sorted into place)"
        if rows_named:
            raise DriveFormatError(path, f"time goes backwards at row {lines[i]}: {back}", column=time_column)
        raise DriveFormatError(path, f"time goes backwards: {back}", line=int(lines[i]), column=time_column)
    by_time = np.argsort(t, kind="stable")
    in_order = t[by_time]
    repeated = np.zeros(len(t), dtype=bool)
    repeated[by_time[1:][in_order[1:] == in_order[:-1]]] = True  # the first row with a stamp is kept
    late = np.zeros(len(t), dtype=bool)
    late[1:] = late_by > 0.0
    late &= ~repeated
    for i in np.flatnonzero(repeated).tolist():
        report.reject(f"{path.name}: repeated time stamp", f"{label} {lines[i]}")
    n_late = int(late.sum())
    if n_late:
        for i in np.flatnonzero(late).tolist():
            report.fix(f"{path.name}: sample out of time order, sorted into place", f"{label} {lines[i]}")
        worst_s = float(late_by[late[1:]].max()) / per_s
        report.note(f"{path.name}: {n_late} sample{'s' if n_late > 1 else ''} out of time order (up to {worst_s:.3g} s late, "
                    f"less than the {window_s:g} s reorder window) sorted into place")
    return by_time[~repeated[by_time]]

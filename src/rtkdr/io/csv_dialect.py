"""The CSV dialect of a drive table: its field separator (from the header row) and its decimal mark.

The format is comma-separated with decimal points; a spreadsheet in a comma-decimal locale saves
``t_s;lat_deg`` rows with ``1,5`` numbers, and some loggers write tabs. :func:`separator` reads the
header row to tell (docs/drive_format.md "Untidy tables"); :class:`DecimalMarks` reads the decimal
commas of a semicolon- or tab-separated table and refuses a table that writes both marks.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

from rtkdr.io.errors import DriveFormatError, ReadReport

SEPARATORS = {",": "comma", ";": "semicolon", "\t": "tab"}
"""Field separators read: the format's comma, and what spreadsheets in comma-decimal locales and loggers write."""


def open_csv(path: Path):
    """The table opened for the csv module; a file that cannot be opened is a DriveFormatError naming it."""
    try:
        return path.open(newline="", encoding="utf-8-sig")  # -sig: a byte-order mark (Excel's "CSV UTF-8") is not text
    except OSError as exc:
        raise DriveFormatError(path, f"cannot open: {exc.strerror}") from exc


def _header_line(path: Path) -> tuple[str, int] | None:
    """The raw header line (the first that is not a comment or blank) and its number, or None."""
    handle = open_csv(path)
    with handle:
        try:
            for line_no, line in enumerate(handle, start=1):
                text = line.strip()
                if text and not text.startswith("#") and text.strip(",;\t \"") != "":
                    return line.rstrip("\r\n"), line_no
        except UnicodeDecodeError as exc:
            raise not_utf8(path, exc) from exc
    return None


def separator(path: Path, required: tuple[str, ...] = ()) -> str:
    """The table's field separator: the comma, unless the header row has none and splits at ';' or a tab into
    the ``required`` columns (or, with none required, into several). A header that looks semicolon- or
    tab-separated but lacks a required column even so is a DriveFormatError saying both."""
    found = _header_line(path)
    if found is None or "," in found[0]:
        return ","
    line, line_no = found
    for sep in (";", "\t"):
        if sep not in line:
            continue
        cells = [c.strip() for c in next(csv.reader([line], delimiter=sep))]
        missing = [name for name in required if name not in cells]
        if not missing and len(cells) > 1:
            return sep
        if missing:
            raise DriveFormatError(path, f"looks {SEPARATORS[sep]}-separated (header split at the {SEPARATORS[sep]}: {', '.join(cells)}) "
                                         f"but has no column '{missing[0]}'", line=line_no, column=missing[0])
    return ","


def missing_column(path: Path, name: str, header: list[str], line_no: int) -> DriveFormatError:
    hint = ""
    if len(header) == 1 and any(c in header[0] for c in " |"):
        hint = "; the header has no comma: only comma-, semicolon- and tab-separated tables are read"
    return DriveFormatError(path, f"missing required column '{name}' (header: {', '.join(header)}){hint}", line=line_no, column=name)


def not_utf8(path: Path, exc: UnicodeDecodeError) -> DriveFormatError:
    """The error naming the line of the first byte that is not UTF-8 (the decoder reads ahead in blocks, so
    the csv reader's line count is not it)."""
    try:
        data = path.read_bytes()
        data.decode("utf-8")
    except UnicodeDecodeError as first:
        line = data.count(b"\n", 0, first.start) + 1
        return DriveFormatError(path, f"not UTF-8 text: {first.reason} (byte 0x{data[first.start]:02x}; save it as UTF-8)", line=line)
    except OSError:
        pass
    return DriveFormatError(path, f"not UTF-8 text: {exc.reason}")


_DECIMAL_COMMA = re.compile(r"[+-]?(\d+,\d*|,\d+)([eE][+-]?\d+)?")


class DecimalMarks:
    """The decimal mark of a semicolon- or tab-separated table: a comma (as a comma-decimal locale's spreadsheet
    writes, ``1,5``) is read as the point, counted; a file writing both marks is refused (which is it?)."""

    def __init__(self, path: Path, report: ReadReport):
        self.path, self.report = path, report
        self.first_point: int | None = None
        self.first_comma: int | None = None
        self.n_comma = 0

    def comma(self, cell: str, line_no: int, name: str) -> float | None:
        """The value of a decimal-comma number (None: not one)."""
        if _DECIMAL_COMMA.fullmatch(cell) is None:
            return None
        if self.first_point is not None:
            raise DriveFormatError(self.path, f"'{cell}' has a decimal comma, but line {self.first_point} writes a decimal point: "
                                              "which is the decimal mark? (write one)", line=line_no, column=name)
        if self.first_comma is None:
            self.first_comma = line_no
        self.n_comma += 1
        self.report.fix(f"{self.path.name}: decimal comma read as a decimal point", f"line {line_no}")
        return float(cell.replace(",", "."))

    def point(self, cell: str, line_no: int, name: str) -> None:
        if self.first_comma is not None:
            raise DriveFormatError(self.path, f"'{cell}' has a decimal point, but line {self.first_comma} writes a decimal comma: "
                                              "which is the decimal mark? (write one)", line=line_no, column=name)
        if self.first_point is None:
            self.first_point = line_no

    def say(self, sep_name: str) -> None:
        if self.n_comma:
            self.report.note(f"{self.path.name}: {self.n_comma} decimal commas read as decimal points ({sep_name}-separated, "
                             f"as a comma-decimal locale writes; first on line {self.first_comma})")

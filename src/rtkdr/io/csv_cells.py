"""CSV cells as bytes, a column at a time (issue 13): numbers in ``%.Nf``, flags and short texts are
formatted into ``(rows, width)`` uint8 matrices, each cell right-aligned with its length beside it, and
the rows are packed from them with one boolean mask: no Python string per cell or per row.

The digits are Python's ``fmt % v`` (:func:`format_column`, the reference): the integer part is split off
(exact in binary floating point), the fraction scaled by 10**N and rounded half to even; a scaled fraction
within two ulps of a rounding boundary (where the scaling's own rounding could tip it) and an integer part
beyond 2**52 are formatted by Python instead. A non-finite value is an empty cell.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

FIXED_FORMAT = re.compile(r"%\.(\d)f")
MAX_SPLIT = 2.0**52  # integer parts up to here are exact in int64 arithmetic
MAX_INT_DIGITS = 16  # digits of an integer part below MAX_SPLIT
CHUNK_ROWS = 65536  # rows packed at a time (bounds the packing matrices: ~20 MB for a track's 22 columns)
SPACE, MINUS, POINT, COMMA, NEWLINE, ZERO = (ord(c) for c in " -.,\n0")


@dataclass(frozen=True)
class Cells:
    """A column's cells: ``data`` (n, width) uint8, each cell's bytes at the right end of its row;
    ``length`` (n,) int64, the bytes each cell uses (0: empty)."""

    data: np.ndarray
    length: np.ndarray

    def strings(self) -> list[str]:
        """The cells as text (tests, and the few cells Python formats)."""
        width = self.data.shape[1]
        return [bytes(row[width - k:]).decode("utf-8") if k else "" for row, k in zip(self.data, self.length.tolist())]


def format_column(values: np.ndarray, fmt: str) -> list[str]:
    """``fmt % v`` for every value of a float column, "" where it is not finite (the reference formatting)."""
    out = list(map(fmt.__mod__, values.tolist()))
    for i in np.flatnonzero(~np.isfinite(values)).tolist():
        out[i] = ""
    return out


def fixed(values: np.ndarray, fmt: str) -> Cells:
    """``fmt % v`` of a float column as cells; ``%.Nf`` is formatted here, any other format by Python."""
    values = np.asarray(values, dtype=float)
    m = FIXED_FORMAT.fullmatch(fmt)
    if m is None:
        return texts(format_column(values, fmt))
    nd = int(m.group(1))
    n = len(values)
    finite = np.isfinite(values)
    a = np.abs(np.where(finite, values, 0.0))
    huge = a >= MAX_SPLIT
    a = np.where(huge, 0.0, a)
    ip = np.floor(a)
    scaled = (a - ip) * 10.0**nd
    rounded = np.rint(scaled)
    by_python = finite & (huge | (np.abs(scaled - np.floor(scaled) - 0.5) <= 2.0 * np.spacing(scaled)))
    carry = rounded >= 10.0**nd
    whole = ip.astype(np.int64) + carry
    frac = np.where(carry, 0.0, rounded).astype(np.int64)
    n_int = np.ones(n, dtype=np.int64)
    for k in range(1, MAX_INT_DIGITS + 1):
        n_int += whole >= 10**k
    negative = np.signbit(values) & finite
    length = np.where(finite, negative + n_int + (nd + 1 if nd else 0), 0)
    python = {i: fmt % values[i] for i in np.flatnonzero(by_python).tolist()}
    # at least room for the fraction, the point and a digit: the digit loops write those columns for every row
    width = max(int(length.max()) if n else 0, max(map(len, python.values()), default=0), (nd + 1 if nd else 0) + 1)
    data = np.empty((n, width), dtype=np.uint8)
    col = width - 1
    for k in range(nd):
        data[:, col] = ZERO + frac % 10
        frac //= 10
        col -= 1
    if nd:
        data[:, col] = POINT
        col -= 1
    # every integer digit a cell of the widest may have; a shorter cell's leading zeros lie outside its length
    for _ in range(min(int(n_int.max()) if n else 0, col + 1)):
        data[:, col] = ZERO + whole % 10
        whole //= 10
        col -= 1
    data[:, : col + 1] = SPACE
    rows = np.flatnonzero(negative & ~by_python)
    data[rows, width - length[rows]] = MINUS
    for i, text in python.items():
        encoded = text.encode("ascii")
        data[i, width - len(encoded):] = np.frombuffer(encoded, dtype=np.uint8)
        length[i] = len(encoded)
    return Cells(data, length.astype(np.int64))


def flags(values: np.ndarray) -> Cells:
    """A boolean column as ``1`` / ``0``."""
    v = np.asarray(values, dtype=bool)
    return Cells(np.where(v, ord("1"), ord("0")).astype(np.uint8).reshape(-1, 1), np.ones(len(v), dtype=np.int64))


def texts(values) -> Cells:
    """A text column (any Unicode, written as UTF-8). Built from its distinct values: the track's texts
    (mode, status, reasons, fault flags) take a handful each."""
    strings = [str(v) for v in values]
    index: dict[str, int] = {}
    codes = np.fromiter((index.setdefault(s, len(index)) for s in strings), dtype=np.int64, count=len(strings))
    encoded = [s.encode("utf-8") for s in index]
    width = max(map(len, encoded), default=0) or 1
    table = np.full((max(len(encoded), 1), width), SPACE, dtype=np.uint8)
    for j, e in enumerate(encoded):
        if e:
            table[j, width - len(e):] = np.frombuffer(e, dtype=np.uint8)
    lengths = np.array([len(e) for e in encoded] or [0], dtype=np.int64)
    return Cells(table[codes], lengths[codes])


def pack(columns: list[Cells]) -> bytes:
    """The rows as CSV bytes: each row's cells joined by ``,`` and ended by a newline."""
    if not columns:
        return b""
    n = len(columns[0].length)
    widths = [c.data.shape[1] for c in columns]
    total = sum(widths) + len(columns)
    out = []
    for r0 in range(0, n, CHUNK_ROWS):
        r1 = min(n, r0 + CHUNK_ROWS)
        block = np.empty((r1 - r0, total), dtype=np.uint8)
        keep = np.empty((r1 - r0, total), dtype=bool)
        at = 0
        for j, (c, w) in enumerate(zip(columns, widths)):
            block[:, at:at + w] = c.data[r0:r1]
            keep[:, at:at + w] = np.arange(w) >= (w - c.length[r0:r1])[:, None]
            at += w
            block[:, at] = COMMA if j < len(columns) - 1 else NEWLINE
            keep[:, at] = True
            at += 1
        out.append(block[keep].tobytes())  # row-major: the rows in order, each row's bytes in order
    return b"".join(out)

"""numpy <-> pyarrow columns through their buffers, for the columnar reader and writers.

Why not ``pa.array(...)`` / ``ChunkedArray.to_numpy()``: both look for pandas first, and importing
pandas (when it is installed) costs ~0.27 s, as much as reading a 26-minute drive. Building
arrays from buffers, and scalars from one-row arrays, never touches it (tests/test_columnar_io.py
checks that reading and writing a drive leaves pandas unimported). Callers import pyarrow
themselves first (it is optional: without it they take their pure-Python path).
"""

from __future__ import annotations

import numpy as np


def floats(column) -> np.ndarray:
    """A float64 (Chunked)Array as a writable numpy array of shape (n,), nulls as nan."""
    chunks = column.chunks if hasattr(column, "chunks") else [column]
    parts = []
    for ch in chunks:
        n, off = len(ch), ch.offset
        validity, data = ch.buffers()[:2]
        values = np.frombuffer(data, dtype=np.float64, count=n, offset=off * 8) if n else np.zeros(0)
        if ch.null_count:
            valid = np.unpackbits(np.frombuffer(validity, dtype=np.uint8), bitorder="little")[off:off + n].astype(bool)
            values = np.where(valid, values, np.nan)
        parts.append(values)
    return np.concatenate(parts) if parts else np.zeros(0)


def float_array(values: np.ndarray):
    import pyarrow as pa

    v = np.ascontiguousarray(values, dtype=np.float64)
    return pa.Array.from_buffers(pa.float64(), len(v), [None, pa.py_buffer(v)])


def int_array(values: np.ndarray):
    import pyarrow as pa

    v = np.ascontiguousarray(values, dtype=np.int64)
    return pa.Array.from_buffers(pa.int64(), len(v), [None, pa.py_buffer(v)])


def bool_array(values: np.ndarray):
    import pyarrow as pa

    v = np.asarray(values, dtype=bool)
    return pa.Array.from_buffers(pa.bool_(), len(v), [None, pa.py_buffer(np.packbits(v, bitorder="little"))])


def string_array(texts: list[str]):
    """A pyarrow string array of ``texts`` (any Unicode; UTF-8 inside)."""
    import pyarrow as pa

    encoded = [t.encode("utf-8") for t in texts]
    offsets = np.zeros(len(encoded) + 1, dtype=np.int64)
    np.cumsum(np.fromiter(map(len, encoded), dtype=np.int64, count=len(encoded)), out=offsets[1:])
    if offsets[-1] >= 2**31:
        return pa.Array.from_buffers(pa.large_string(), len(encoded), [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))])
    return pa.Array.from_buffers(pa.string(), len(encoded), [None, pa.py_buffer(offsets.astype(np.int32)), pa.py_buffer(b"".join(encoded))])

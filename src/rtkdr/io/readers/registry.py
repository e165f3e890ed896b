"""Pick a reader for a raw log: by ``kind``, else by suffix, else by sniffing the first bytes.

``open_reader(path_or_file, report=..., context=...)`` returns an iterator of
the typed records of :mod:`rtkdr.core.types` (GnssFix, WheelSpeeds, YawRate,
Imu, ...), all on the UTC unix clock, SI units. Recoverable problems are
counted in ``report``; fatal ones raise :class:`DriveFormatError`.
"""

from __future__ import annotations

import io
import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.readers.context import ReaderContext

SNIFF_BYTES = 65536
"""How much of a file the content sniffer looks at (a few UBX epochs / NMEA seconds)."""

ReadFn = Callable[..., Iterator[Any]]


@dataclass(frozen=True)
class ReaderSpec:
    """A registered reader: ``kind`` name, file suffixes it owns, and the function.

    ``read(stream, name=..., report=..., context=...)`` takes a binary stream;
    readers with ``needs_path`` (bag folders, sqlite) get the path instead.
    """

    kind: str
    suffixes: tuple[str, ...]
    read: Callable[[], ReadFn]
    description: str
    needs_path: bool = False


def _lazy(module: str, func: str) -> Callable[[], ReadFn]:
    # Import on use: the CAN and bag readers pull in python-can/cantools/rosbags.
    def load() -> ReadFn:
        import importlib

        return getattr(importlib.import_module(module), func)

    return load


READERS: dict[str, ReaderSpec] = {}


def register_reader(spec: ReaderSpec) -> None:
    """Add (or replace) a reader; suffixes are matched case-insensitively."""
    READERS[spec.kind] = spec


for _spec in (
    ReaderSpec("nmea", (".nmea", ".nma", ".gps"), _lazy("rtkdr.io.readers.nmea", "read_nmea"), "NMEA 0183 (any talker, mixed junk, Android GnssLogger)"),
    ReaderSpec("ubx", (".ubx",), _lazy("rtkdr.io.readers.ubx", "read_ubx"), "u-blox UBX: NAV-PVT/HPPOSLLH/STATUS, ESF-MEAS"),
    ReaderSpec("pos", (".pos",), _lazy("rtkdr.io.readers.rtklib", "read_pos"), "RTKLIB solution file"),
    ReaderSpec("candump", (), _lazy("rtkdr.io.readers.can", "read_candump"), "candump -L log + DBC via [can] map"),
    ReaderSpec("asc", (".asc",), _lazy("rtkdr.io.readers.can", "read_asc"), "Vector ASC + DBC via [can] map"),
    ReaderSpec("blf", (".blf",), _lazy("rtkdr.io.readers.can", "read_blf"), "Vector BLF + DBC via [can] map"),
    ReaderSpec("trc", (".trc",), _lazy("rtkdr.io.readers.can", "read_trc"), "PEAK TRC + DBC via [can] map"),
    ReaderSpec("rosbag", (".bag", ".db3", ".mcap"), _lazy("rtkdr.io.readers.rosbag", "read_rosbag"), "ROS 1/2 bag (needs rosbags)", needs_path=True),
):
    register_reader(_spec)

_CANDUMP_RE = re.compile(rb"^\s*\(\d+(?:\.\d+)?\)\s+\S+\s+[0-9A-Fa-f]{1,8}#", re.M)
_NMEA_RE = re.compile(rb"\$[A-Z]{2}(?:GGA|RMC|GNS|GST|VTG|GLL|GSA|GSV|ZDA|TXT),")
_UBX_NAV_IDS = {(0x01, 0x07), (0x01, 0x14), (0x01, 0x03), (0x10, 0x02)}


def _ubx_frames(head: bytes) -> tuple[int, bool]:
    """(number of checksum-valid UBX frames, whether one is a message we read) in ``head``."""
    from rtkdr.io.readers.framing import Framer, Truncated, UbxFrame

    keys: list[tuple[int, int]] = []
    pos = 0
    while pos < len(head):
        framer = Framer(kinds=("ubx",))
        frames = framer.feed(head[pos:]) + framer.finish()
        keys += [f.key for f in frames if isinstance(f, UbxFrame)]
        if not (frames and isinstance(frames[-1], Truncated)):
            break
        # a frame running past the end of the head may be a false sync: look for frames after its sync byte
        pos += frames[-1].offset + 1
    return len(keys), any(k in _UBX_NAV_IDS for k in keys)


def sniff_kind(head: bytes, name: str = "<stream>") -> str:
    """Guess the reader kind from the first bytes of a file; DriveFormatError if nothing fits."""
    if head.startswith(b"LOGG"):
        return "blf"
    if head.startswith(b"#ROSBAG") or head.startswith(b"SQLite format 3") or head.startswith(b"\x89MCAP"):
        return "rosbag"
    if head.startswith(b";$FILEVERSION") or b"\n;$FILEVERSION" in head[:512]:
        return "trc"
    if _CANDUMP_RE.search(head[:4096]):
        return "candump"
    if re.search(rb"^date \w", head[:512], re.M) and (b"base hex" in head or b"Begin Triggerblock" in head):
        return "asc"
    if head.lstrip().startswith(b"%") and (b"latitude(" in head or b"x-ecef(" in head or b"RTKLIB" in head):
        return "pos"
    n_ubx, useful = _ubx_frames(head)
    has_nmea = _NMEA_RE.search(head) is not None
    if n_ubx and (useful or not has_nmea):
        return "ubx"
    if has_nmea:
        return "nmea"
    raise DriveFormatError(name, "unrecognised log format (not NMEA, UBX, RTKLIB .pos, candump, ASC, BLF, TRC or a bag)")


def detect_kind(path: str | os.PathLike[str] | None, head: bytes, name: str) -> str:
    """Suffix first (unambiguous suffixes only), then content."""
    if path is not None:
        suffix = Path(path).suffix.lower()
        for spec in READERS.values():
            if suffix in spec.suffixes:
                return spec.kind
        if Path(path).is_dir():
            return "rosbag"
    return sniff_kind(head, name)


def open_reader(
    path_or_file: str | os.PathLike[str] | IO[bytes],
    *,
    kind: str | None = None,
    report: ReadReport,
    context: ReaderContext | None = None,
) -> Iterator[Any]:
    """Iterate the typed records of one raw log (path, or binary file-like object).

    ``kind`` forces a reader (one of ``READERS``; ``"can"`` = any CAN log format by
    suffix/content). Unknown kinds and unrecognisable content raise DriveFormatError.
    The file is opened lazily and closed when the iterator is exhausted or closed.
    """
    ctx = context if context is not None else ReaderContext()
    if isinstance(path_or_file, (str, os.PathLike)):
        path: Path | None = Path(path_or_file)
        name = str(path)
    else:
        path = None
        name = str(getattr(path_or_file, "name", "<stream>"))
    if kind is not None and kind != "can" and kind not in READERS:
        raise DriveFormatError(name, f"unknown reader kind {kind!r}; known: {', '.join(READERS)}")
    if path is not None and not path.exists():
        raise DriveFormatError(name, "no such file")
    return _iterate(path_or_file, path, name, kind, report, ctx)


def _iterate(src: Any, path: Path | None, name: str, kind: str | None, report: ReadReport,
             ctx: ReaderContext) -> Iterator[Any]:
    if path is not None and path.is_dir():
        k = kind or "rosbag"
        yield from READERS[k].read()(path, name=name, report=report, context=ctx)
        return
    stream: IO[bytes]
    own = path is not None
    if own:
        assert path is not None
        stream = open(path, "rb")
    else:
        stream = src
        if not (hasattr(stream, "seekable") and stream.seekable()):
            # Sniffing needs to look ahead; a pipe is read whole (logs we read fit in memory).
            stream = io.BytesIO(stream.read())
    try:
        k = kind
        if k is None or k == "can":
            pos = stream.tell()
            head = stream.read(SNIFF_BYTES)
            stream.seek(pos)
            if not isinstance(head, bytes):
                raise DriveFormatError(name, "readers need a binary stream (open the file with 'rb')")
            k = detect_kind(path, head, name)
            if kind == "can" and k not in ("candump", "asc", "blf", "trc"):
                raise DriveFormatError(name, f"kind='can' but the content looks like {k}")
        spec = READERS[k]
        if spec.needs_path:
            if path is None:
                raise DriveFormatError(name, f"the {k} reader needs a file path, not a stream")
            stream.close()
            own = False
            yield from spec.read()(path, name=name, report=report, context=ctx)
        else:
            yield from spec.read()(stream, name=name, report=report, context=ctx)
    finally:
        if own:
            stream.close()

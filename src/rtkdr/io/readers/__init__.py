"""Raw device-log readers: NMEA, UBX, RTKLIB .pos, CAN (candump/ASC/BLF/TRC + DBC), ROS bags.

Every reader yields the typed records of :mod:`rtkdr.core.types` on the UTC
unix clock in SI units, counts what it skips in a :class:`ReadReport` and
raises :class:`DriveFormatError` (file + line) for what it cannot read at all.
Use :func:`open_reader`; it picks the reader by suffix, then by content.
"""

from rtkdr.io.readers.canmap import CanMap, CanSignal, parse_can_map
from rtkdr.io.readers.context import ReaderContext
from rtkdr.io.readers.registry import READERS, open_reader, sniff_kind
from rtkdr.io.readers.streamcheck import StreamStats, check_stream

__all__ = [
    "READERS",
    "CanMap",
    "CanSignal",
    "ReaderContext",
    "StreamStats",
    "check_stream",
    "open_reader",
    "parse_can_map",
    "sniff_kind",
]

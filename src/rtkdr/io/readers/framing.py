"""One push framer for the byte streams GNSS receivers send: NMEA 0183 lines, u-blox UBX frames, RTCM 3 messages.

Bytes go in as they arrive (a file read in chunks, a serial port, a TCP
socket), frames come out::

    framer = Framer(kinds=("nmea", "ubx"))
    for chunk in chunks:
        for frame in framer.feed(chunk):
            ...
    for frame in framer.finish():   # what is left at the end of the stream
        ...

A frame is cut the same way whatever the chunking (tests/test_framing.py
splits a stream at every byte; only :class:`Garbage` may come in more pieces). Every byte of the stream is in exactly one
frame, and every frame carries ``offset``, the stream position of its first
byte, for error messages:

- :class:`UbxFrame`: ``B5 62``, class, id, 16-bit little-endian length,
  payload, 8-bit Fletcher checksum over class..payload -- checked;
- :class:`RtcmFrame`: ``D3``, 6 zero bits, 10-bit length, payload,
  CRC-24Q -- checked;
- :class:`TextLine`: bytes outside binary frames, cut after each ``\\n`` and
  before a binary frame's sync (u-blox receivers interleave NMEA and UBX).
  ``.nmea`` scans it for ``$ADDR,...*hh`` sentences (:func:`scan_nmea_line`,
  checksum checked), so NMEA is framed by line exactly as the NMEA reader
  always did;
- :class:`Garbage`: bytes outside frames when lines are not wanted
  (``lines=False``: a pure RTCM stream), or a line longer than
  ``max_line_bytes`` (binary noise, a wrong baud rate);
- :class:`BadFrame`: a sync whose frame fails its checksum, header or length
  check. Only the sync byte is consumed (``data``): the framer resynchronises
  one byte on, since the sync may have been junk;
- :class:`Truncated`: at :meth:`Framer.finish`, a binary frame cut off by the
  end of the stream.

``Framer.counts`` counts frames and garbage by kind. Standard library only.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass

UBX_SYNC = b"\xb5\x62"
UBX_HEADER_LEN = 6  # sync, class, id, length
UBX_CHECKSUM_LEN = 2
RTCM_PREAMBLE = 0xD3
RTCM_HEADER_LEN = 3  # preamble, 6 reserved bits + 10-bit length
RTCM_CRC_LEN = 3
RTCM_MIN_PAYLOAD = 2  # the 12-bit message number needs two bytes
KINDS = ("nmea", "ubx", "rtcm3")

# $ + address + optional ,fields + * + up to 2 checksum chars. Field bytes: printable ASCII
# except '$' and '*', so a sentence never swallows binary junk or the next sentence.
NMEA_SENTENCE_RE = re.compile(rb"\$([A-Z][A-Z0-9]{1,9})((?:,[\x20-\x23\x25-\x29\x2b-\x7e]*)?)\*([\x20-\x7e]{0,2})")
NMEA_TRUNCATED_RE = re.compile(rb"\$[A-Z][A-Z0-9]{1,9},")
_HEX = b"0123456789ABCDEFabcdef"

NON_NMEA = "non-NMEA line"
TRUNCATED_SENTENCE = "truncated sentence (no checksum)"
JUNK_LINE = "junk line ('$' but no sentence)"


# ---------------------------------------------------------------- checksums
def ubx_checksum(body: bytes) -> bytes:
    """8-bit Fletcher checksum over class, id, length and payload (2 bytes, CK_A CK_B)."""
    a = b = 0
    for byte in body:
        a = (a + byte) & 0xFF
        b = (b + a) & 0xFF
    return bytes((a, b))


def nmea_checksum_ok(address: bytes, fields: bytes, given: bytes) -> bool:
    """XOR of every byte between '$' and '*' equals the two hex digits ``given``."""
    if len(given) != 2 or given[0] not in _HEX or given[1] not in _HEX:
        return False
    c = 0
    for b in address:
        c ^= b
    for b in fields:
        c ^= b
    return c == int(given, 16)


def _crc24q_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 16
        for _ in range(8):
            crc <<= 1
            if crc & 0x1000000:
                crc ^= 0x1864CFB
        table.append(crc & 0xFFFFFF)
    return tuple(table)


_CRC24Q = _crc24q_table()


def crc24q(data: bytes) -> int:
    """CRC-24Q (Qualcomm; RTCM 10403 section 4) of ``data``; 0 over a whole intact RTCM3 frame."""
    crc = 0
    for byte in data:
        crc = ((crc << 8) & 0xFFFFFF) ^ _CRC24Q[(crc >> 16) ^ byte]
    return crc


# ---------------------------------------------------------------- NMEA lines
@dataclass(frozen=True, slots=True)
class NmeaSentence:
    """One ``$ADDR,fields*hh`` found in a line; ``ok`` = its checksum is right. ``start``/``end``: index in the line."""

    address: bytes
    fields: bytes
    checksum: bytes
    raw: bytes
    start: int
    end: int

    @property
    def ok(self) -> bool:
        return nmea_checksum_ok(self.address, self.fields, self.checksum)


@dataclass(frozen=True, slots=True)
class NmeaLine:
    """What a line holds: its sentences (in order) and what is wrong with the rest, if anything.

    ``problem`` is None for a blank line or a line whose every '$' starts a
    sentence; else one of ``NON_NMEA`` (no '$' at all), ``TRUNCATED_SENTENCE``
    (a sentence cut off before its '*', alone or after the last complete one),
    ``JUNK_LINE`` ('$' but nothing like a sentence).
    """

    sentences: tuple[NmeaSentence, ...]
    problem: str | None


def scan_nmea_line(line: bytes) -> NmeaLine:
    """The sentences of one line of text (a byte-level scan: binary junk, CR/LF variants, any talker)."""
    found = tuple(
        NmeaSentence(m.group(1), m.group(2), m.group(3), m.group(0), m.start(), m.end())
        for m in NMEA_SENTENCE_RE.finditer(line)
    )
    if not found:
        if not line.strip():
            return NmeaLine((), None)
        if b"$" not in line:
            return NmeaLine((), NON_NMEA)
        if NMEA_TRUNCATED_RE.search(line):
            return NmeaLine((), TRUNCATED_SENTENCE)
        return NmeaLine((), JUNK_LINE)
    # a sentence cut off before its '*' may follow the last complete one
    problem = TRUNCATED_SENTENCE if NMEA_TRUNCATED_RE.search(line, found[-1].end) else None
    return NmeaLine(found, problem)


# ---------------------------------------------------------------- frames
@dataclass(frozen=True, slots=True)
class UbxFrame:
    """A checksum-valid UBX frame; ``raw`` is the whole frame, sync to checksum."""

    offset: int
    raw: bytes

    @property
    def key(self) -> tuple[int, int]:
        return self.raw[2], self.raw[3]

    @property
    def payload(self) -> bytes:
        return self.raw[UBX_HEADER_LEN:-UBX_CHECKSUM_LEN]


@dataclass(frozen=True, slots=True)
class RtcmFrame:
    """A CRC-valid RTCM3 frame; ``raw`` is the whole frame, preamble to CRC."""

    offset: int
    raw: bytes

    @property
    def number(self) -> int:
        """The message number (DF002): the first 12 bits of the payload."""
        return (self.raw[3] << 4) | (self.raw[4] >> 4)

    @property
    def payload(self) -> bytes:
        return self.raw[RTCM_HEADER_LEN:-RTCM_CRC_LEN]


@dataclass(frozen=True, slots=True)
class TextLine:
    """Bytes outside binary frames: one line (with its ``\\n``) or the text before a binary frame."""

    offset: int
    data: bytes

    @property
    def nmea(self) -> NmeaLine:
        """The line scanned for NMEA sentences (scanned again at each access: keep the result)."""
        return scan_nmea_line(self.data)


@dataclass(frozen=True, slots=True)
class Garbage:
    """Bytes that are no frame (``reason``: "outside frames" or "no line end")."""

    offset: int
    data: bytes
    reason: str


@dataclass(frozen=True, slots=True)
class BadFrame:
    """A sync whose frame failed a check; ``data`` is the one sync byte consumed."""

    offset: int
    data: bytes
    reason: str  # "ubx checksum" | "ubx length" | "rtcm3 header" | "rtcm3 crc"


@dataclass(frozen=True, slots=True)
class Truncated:
    """A binary frame cut off by the end of the stream (all its bytes)."""

    offset: int
    data: bytes
    kind: str  # "ubx" | "rtcm3"


Frame = UbxFrame | RtcmFrame | TextLine | Garbage | BadFrame | Truncated


class Framer:
    """Push framer: ``feed(bytes)`` -> the frames completed by them; the incomplete tail is kept.

    ``kinds``: which of "nmea", "ubx", "rtcm3" to frame. Without "ubx" a
    ``B5 62`` is text, without "rtcm3" a ``D3`` is text. ``lines``: cut text
    into :class:`TextLine` frames, else it is :class:`Garbage`, handed out at
    once (default: lines when "nmea" is framed). ``max_line_bytes``: a line
    still without ``\\n`` (or a sync) past this many bytes is :class:`Garbage`
    (None: no limit, as for files). ``max_ubx_payload``: a UBX length above
    this is a false sync (:class:`BadFrame` "ubx length"; None: any 16-bit
    length, as for files).
    """

    def __init__(self, kinds: Iterable[str] = ("nmea", "ubx"), *, lines: bool | None = None,
                 max_line_bytes: int | None = None, max_ubx_payload: int | None = None):
        self.kinds = frozenset(kinds)
        unknown = self.kinds - set(KINDS)
        if unknown:
            raise ValueError(f"frame kinds must be among {KINDS}, not {sorted(unknown)}")
        self.lines = "nmea" in self.kinds if lines is None else lines
        self.max_line_bytes = max_line_bytes
        self.max_ubx_payload = max_ubx_payload
        self.counts: Counter = Counter()
        self._ubx = "ubx" in self.kinds
        self._rtcm = "rtcm3" in self.kinds
        self._buf = bytearray()
        self._base = 0  # stream offset of _buf[0]

    def feed(self, data: bytes) -> list[Frame]:
        """The frames that ``data`` (after what was kept) completes, in stream order."""
        self._buf += data
        return self._drain()

    def finish(self) -> list[Frame]:
        """End of stream: the kept tail as a frame (text, garbage or a truncated binary frame)."""
        buf = self._buf
        out: list[Frame] = []
        if buf:
            data = bytes(buf)
            if self._sync_at(buf, 0, len(buf)) is not None:
                kind = "rtcm3" if buf[0] == RTCM_PREAMBLE else "ubx"
                out.append(self._count(Truncated(self._base, data, kind)))
            elif self.lines:
                out.append(self._count(TextLine(self._base, data)))
            else:
                out.append(self._count(Garbage(self._base, data, "outside frames")))
            self._base += len(buf)
            buf.clear()
        return out

    # ------------------------------------------------------------------
    def _sync_at(self, buf: bytearray, pos: int, n: int) -> str | None:
        """The binary frame kind whose whole sync is at ``pos`` (None: text, or a lone B5 at the end of the buffer)."""
        b = buf[pos]
        if self._ubx and b == UBX_SYNC[0] and (pos + 1 == n or buf[pos + 1] == UBX_SYNC[1]):
            return "ubx" if pos + 1 < n else None
        if self._rtcm and b == RTCM_PREAMBLE:
            return "rtcm3"
        return None

    def _next_sync(self, buf: bytearray, pos: int) -> int:
        """Index of the next binary sync at or after ``pos`` (-1: none)."""
        best = -1
        if self._ubx:
            best = buf.find(UBX_SYNC, pos)
        if self._rtcm:
            r = buf.find(RTCM_PREAMBLE, pos)
            if r >= 0 and (best < 0 or r < best):
                best = r
        return best

    def _count(self, frame: Frame) -> Frame:
        t = type(frame)
        if t is TextLine:
            self.counts["text lines"] += 1
        elif t is UbxFrame:
            self.counts["ubx frames"] += 1
        elif t is RtcmFrame:
            self.counts["rtcm3 frames"] += 1
        elif t is Garbage:
            self.counts["garbage bytes"] += len(frame.data)
        elif t is BadFrame:
            self.counts[f"bad {frame.reason}"] += 1
        else:
            self.counts[f"truncated {frame.kind} frames"] += 1
        return frame

    def _binary(self, kind: str, buf: bytearray, pos: int, n: int) -> tuple[Frame | None, int]:
        """(frame, next position) for a sync at ``pos``; (None, pos) when more bytes are needed."""
        base = self._base
        if kind == "ubx":
            if n - pos < UBX_HEADER_LEN:
                return None, pos
            length = buf[pos + 4] | (buf[pos + 5] << 8)
            if self.max_ubx_payload is not None and length > self.max_ubx_payload:
                return BadFrame(base + pos, bytes(buf[pos:pos + 1]), "ubx length"), pos + 1
            end = pos + UBX_HEADER_LEN + length + UBX_CHECKSUM_LEN
            if end > n:
                return None, pos
            raw = bytes(buf[pos:end])
            if ubx_checksum(raw[2:-UBX_CHECKSUM_LEN]) != raw[-UBX_CHECKSUM_LEN:]:
                return BadFrame(base + pos, raw[:1], "ubx checksum"), pos + 1
            return UbxFrame(base + pos, raw), end
        if n - pos < RTCM_HEADER_LEN:
            return None, pos
        length = ((buf[pos + 1] & 0x03) << 8) | buf[pos + 2]
        if buf[pos + 1] & 0xFC or length < RTCM_MIN_PAYLOAD:
            return BadFrame(base + pos, bytes(buf[pos:pos + 1]), "rtcm3 header"), pos + 1
        end = pos + RTCM_HEADER_LEN + length + RTCM_CRC_LEN
        if end > n:
            return None, pos
        raw = bytes(buf[pos:end])
        if crc24q(raw) != 0:  # the CRC over header + payload + CRC is 0 for an intact message
            return BadFrame(base + pos, raw[:1], "rtcm3 crc"), pos + 1
        return RtcmFrame(base + pos, raw), end

    def _drain(self) -> list[Frame]:
        buf = self._buf
        n = len(buf)
        out: list[Frame] = []
        pos = 0
        sync = -2  # cached next sync index (-2: not looked up yet; -1: none in the buffer)
        nl = -2  # cached next newline index
        while pos < n:
            kind = self._sync_at(buf, pos, n)
            if kind is not None:
                frame, nxt = self._binary(kind, buf, pos, n)
                if frame is None:
                    break  # wait for the rest of the frame
                out.append(self._count(frame))
                pos = nxt
                continue
            if sync != -1 and sync < pos:
                sync = self._next_sync(buf, pos)
            if not self.lines:
                end = sync if sync >= 0 else n
                if end == n and self._ubx and buf[n - 1] == UBX_SYNC[0]:
                    end -= 1  # a B5 at the end may be the start of a sync: kept for the next bytes
                if end == pos:
                    break
                out.append(self._count(Garbage(self._base + pos, bytes(buf[pos:end]), "outside frames")))
                pos = end
                continue
            if nl != -1 and nl < pos:
                nl = buf.find(b"\n", pos)
            if sync > pos and (nl < 0 or sync < nl):
                out.append(self._count(TextLine(self._base + pos, bytes(buf[pos:sync]))))
                pos = sync
            elif nl >= 0:
                out.append(self._count(TextLine(self._base + pos, bytes(buf[pos:nl + 1]))))
                pos = nl + 1
            else:
                if self.max_line_bytes is not None and n - pos > self.max_line_bytes:
                    out.append(self._count(Garbage(self._base + pos, bytes(buf[pos:]), "no line end")))
                    pos = n
                break
        del buf[:pos]
        self._base += pos
        return out

"""Incremental NMEA / UBX parsing of a live byte stream (serial port, TCP, file).

The log readers (:mod:`rtkdr.io.readers.nmea`, ``ubx``) read whole files; here
bytes arrive in arbitrary chunks, so :class:`GnssStreamParser` pushes them
through the readers' framer (:mod:`rtkdr.io.readers.framing`: NMEA lines, UBX
``B5 62`` frames, both may be interleaved as u-blox receivers do) and hands every sentence / frame to the *same* epoch assembly
the readers use (``NmeaAssembler``, ``UbxState``): dates, heights, fix codes
and GST/hAcc std come out exactly as ``rtkdr run`` would read a recording of
the stream.

Epoch end. The readers close an epoch when the next one begins, which in a
live stream costs one navigation period (100 ms at 10 Hz) of latency. Here an
epoch is closed as soon as it is complete:

* the *signature* -- the set of sentence types (or UBX NAV messages) of an
  epoch -- is learned from the previous epoch; when the open epoch has them
  all, it is emitted at once;
* ``idle()`` (the source calls it when no byte came for ``epoch_idle_s``)
  closes the open epoch: receivers send an epoch as one burst. This closes the
  very first epoch, before any signature is known;
* the next epoch's first sentence closes it (as in the readers).

A sentence that arrives for an epoch already emitted is refused and counted
("after its epoch was emitted"), and joins the signature so the next epochs
wait for it. A fix not newer than the previous one (a receiver sending the
same solution as NMEA and UBX) is refused and counted. Nothing is dropped
without a reason in ``report``; framing problems name the byte of the
stream (since the parser was made: one per connection) where they begin.
"""

from __future__ import annotations

import math
from typing import Any

from rtkdr.core.types import GnssFix
from rtkdr.io.errors import ReadReport
from rtkdr.io.readers.context import ReaderContext
from rtkdr.io.readers.framing import (
    UBX_CHECKSUM_LEN,
    UBX_HEADER_LEN,
    BadFrame,
    Framer,
    Garbage,
    TextLine,
    Truncated,
    UbxFrame,
    scan_nmea_line,
)
from rtkdr.io.readers.nmea import NmeaAssembler, parsed_sentences
from rtkdr.io.readers.ubx import ESF_MEAS, NAV_MESSAGES, NAV_TIMEGPS, UbxState

NAV_PVT = (0x01, 0x07)
MAX_LINE_BYTES = 4096  # a "line" longer than this without a newline is junk (binary noise, wrong baud rate)
MAX_UBX_PAYLOAD = 8192  # longer declared lengths are a false sync in junk
PROTOCOLS = ("auto", "nmea", "ubx")
_KINDS = {"auto": ("nmea", "ubx"), "nmea": ("nmea",), "ubx": ("ubx",)}
_BAD_FRAME = {
    "ubx length": "UBX sync with implausible length (junk)",
    "ubx checksum": "bad UBX checksum (or a false sync in junk)",
}


def _tod_key(msg: Any) -> float | None:
    """The epoch key the NMEA assembler uses (time of day rounded to 1 ms)."""
    v = getattr(msg, "time", None)
    if hasattr(v, "hour"):
        return round(v.hour * 3600.0 + v.minute * 60.0 + v.second + v.microsecond * 1e-6, 3)
    return None


class GnssStreamParser:
    """Bytes in (``feed``), records out: GnssFix (and UBX ESF wheel/IMU records, if the receiver sends them)."""

    def __init__(self, name: str, report: ReadReport, context: ReaderContext, protocol: str = "auto"):
        if protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {PROTOCOLS}, not {protocol!r}")
        self.name = name
        self.report = report
        self.protocol = protocol
        # text is cut into lines even for "ubx": each non-blank line between frames is counted
        self._framer = Framer(_KINDS[protocol], lines=True, max_line_bytes=MAX_LINE_BYTES, max_ubx_payload=MAX_UBX_PAYLOAD)
        self._line_no = 0
        self._nmea = NmeaAssembler(name, report, context)
        self._ubx = UbxState(name, report, context)
        self._last_fix_t = -math.inf
        self.geoid_sep_m = math.nan  # the receiver's latest geoid separation (GGA sep, NAV-PVT height - hMSL)
        # NMEA epoch signature
        self._nmea_sig: frozenset[str] | None = None
        self._nmea_types: set[str] = set()
        self._nmea_epoch_obj: object | None = None
        self._nmea_closed_tod: float | None = None
        # UBX epoch signature
        self._ubx_sig: frozenset[tuple[int, int]] | None = None
        self._ubx_keys: set[tuple[int, int]] = set()
        self._ubx_epoch_obj: object | None = None
        self._ubx_closed_itow: int | None = None

    # ------------------------------------------------------------------ bytes
    def feed(self, data: bytes) -> list:
        """Parse what can be parsed of ``data`` (plus what was buffered); keep the incomplete tail."""
        out: list = []
        for frame in self._framer.feed(data):
            if isinstance(frame, UbxFrame):
                self._ubx_frame(frame.raw, out)
            elif isinstance(frame, TextLine):
                if self.protocol != "ubx":
                    self._nmea_line(frame.data, out)
                elif frame.data.strip():
                    self.report.reject("non-UBX bytes", f"byte {frame.offset}")
            elif isinstance(frame, BadFrame):
                self.report.reject(_BAD_FRAME[frame.reason], f"byte {frame.offset}")
            elif isinstance(frame, Garbage):
                self.report.reject(f"junk: no line end in {MAX_LINE_BYTES} bytes", f"byte {frame.offset}")
        return out

    def idle(self) -> list:
        """No byte for a while: the receiver's burst is over; close the open epochs."""
        out: list = []
        ep = self._nmea.epoch
        if ep is not None:
            self._nmea_sig = frozenset(self._nmea_types)
            self._nmea_closed_tod = ep.tod
            out += self._fixes(self._nmea.flush())
            self._nmea_epoch_obj = None
        if self._ubx.epoch is not None:
            self._ubx_sig = frozenset(self._ubx_keys)
            self._ubx_closed_itow = self._ubx.epoch.itow_ms
            out += self._fixes(self._ubx.flush())
            self._ubx_epoch_obj = None
        return out

    def finish(self) -> list:
        """End of stream: what is buffered and still open."""
        out: list = []
        for frame in self._framer.finish():
            # the unterminated tail (text, or a UBX frame cut off) is read as a last line
            if isinstance(frame, (TextLine, Truncated)) and self.protocol != "ubx":
                self._nmea_line(frame.data, out)
        out += self._fixes(self._nmea.finish())
        out += self._fixes(self._ubx.finish())
        return out

    # ------------------------------------------------------------------ NMEA
    def _nmea_line(self, line: bytes, out: list) -> None:
        self._line_no += 1
        ln = self._line_no
        for stype, addr, msg in parsed_sentences(scan_nmea_line(line), self.report, f"line {ln}"):
            self._nmea_sentence(stype, addr, msg, ln, out)

    def _nmea_sentence(self, stype: str, addr: str, msg: Any, ln: int, out: list) -> None:
        asm = self._nmea
        if stype == "GGA":
            try:
                self.geoid_sep_m = float(msg.sep)
            except (TypeError, ValueError, AttributeError):
                pass  # empty separation field: keep the last known
        tod = _tod_key(msg) if stype != "VTG" else None
        closed = self._nmea_closed_tod
        if closed is not None and (tod == closed or (tod is None and asm.epoch is None)):
            # the epoch was emitted as complete, but the receiver had more: wait for it next time
            self.report.reject("sentence after its epoch was emitted (joins the epoch signature)", f"line {ln} {addr}")
            self._nmea_sig = (self._nmea_sig or frozenset()) | {stype}
            return
        before = asm.epoch
        fixes = list(asm.feed(stype, addr, msg, ln, None))
        if asm.epoch is not before:  # a new epoch began: the previous one ended naturally
            if before is not None and before is self._nmea_epoch_obj:
                self._nmea_sig = frozenset(self._nmea_types)
            self._nmea_types = set()
            self._nmea_epoch_obj = asm.epoch
            self._nmea_closed_tod = None
        out += self._fixes(fixes)
        if asm.epoch is None:
            return
        self._nmea_types.add(stype)
        if self._nmea_sig and self._nmea_types >= self._nmea_sig:
            self._nmea_closed_tod = asm.epoch.tod
            out += self._fixes(asm.flush())
            self._nmea_epoch_obj = None

    # ------------------------------------------------------------------ UBX
    def _ubx_frame(self, raw: bytes, out: list) -> None:
        key = (raw[2], raw[3])
        self.report.accept("ubx frames")
        where = f"ubx frame {self.report.records['ubx frames']}"
        st = self._ubx
        if key == ESF_MEAS:
            out += list(st.esf(raw[UBX_HEADER_LEN:-UBX_CHECKSUM_LEN], where))
            return
        if key not in NAV_MESSAGES:
            return
        if key == NAV_PVT and len(raw) >= UBX_HEADER_LEN + 40:
            pl = raw[UBX_HEADER_LEN:]
            height_mm = int.from_bytes(pl[32:36], "little", signed=True)
            hmsl_mm = int.from_bytes(pl[36:40], "little", signed=True)
            self.geoid_sep_m = (height_mm - hmsl_mm) * 1e-3
        if key != NAV_TIMEGPS and self._ubx_closed_itow is not None and len(raw) >= UBX_HEADER_LEN + 4:
            itow = int.from_bytes(raw[UBX_HEADER_LEN:UBX_HEADER_LEN + 4], "little")
            if itow == self._ubx_closed_itow:
                self.report.reject("UBX NAV message after its epoch was emitted (joins the epoch signature)", where)
                self._ubx_sig = (self._ubx_sig or frozenset()) | {key}
                return
        before = st.epoch
        fixes = list(st.nav(key, raw, where))
        if st.epoch is not before:
            if before is not None and before is self._ubx_epoch_obj:
                self._ubx_sig = frozenset(self._ubx_keys)
            self._ubx_keys = set()
            self._ubx_epoch_obj = st.epoch
            self._ubx_closed_itow = None
        out += self._fixes(fixes)
        if st.epoch is None or key == NAV_TIMEGPS:
            return
        self._ubx_keys.add(key)
        if self._ubx_sig and self._ubx_keys >= self._ubx_sig:
            self._ubx_closed_itow = st.epoch.itow_ms
            out += self._fixes(st.flush())
            self._ubx_epoch_obj = None

    # ------------------------------------------------------------------ out
    def _fixes(self, records) -> list:
        out = []
        for r in records:
            if isinstance(r, GnssFix):
                if not r.t_s > self._last_fix_t:
                    self.report.reject("fix not newer than the previous one (same solution twice?)")
                    continue
                self._last_fix_t = r.t_s
            out.append(r)
        return out

"""NMEA 0183 reader: GGA/GNS + RMC + GST + VTG (+ ZDA date) -> one GnssFix per epoch.

Framing and scanning are our own (io/readers/framing.py, shared with the live
stream parser: lines, then a byte-level regex over each line), so sentences survive
binary junk on the same line (u-blox logs that interleave UBX), Android
GnssLogger wrapping (``NMEA,<sentence>,<unix ms>``), CR/LF variants and any
talker. Every ``$ADDR,...*hh`` found is either counted as a valid sentence
(``report.records["nmea <ADDR>"]``) or rejected with a reason (bad checksum,
unparseable); lines with no sentence are counted as junk. The five sentence
types we use are parsed with pynmeagps.

Epochs: consecutive sentences with the same UTC time of day form one epoch;
sentences without a time (VTG) join the current epoch. Position comes from
GGA or GNS (the first one in the epoch; a second is counted), else from an
RMC with status A. Height = GGA altitude + geoid separation (ellipsoidal); if
the separation is empty the height is nan (the altitude alone is not
ellipsoidal). ``h_std_m`` = hypot(GST std_lat, std_lon).

Date: the epoch's RMC (or ZDA) date; else the previous epoch's time (rolling
over midnight); else the Android host stamp; else ``ReaderContext.date``.
Epochs before any date is known wait for the first one and are dated
backwards from it; if none ever comes they are rejected ("no date").
"""

from __future__ import annotations

import datetime as dt
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import IO, Any

import pynmeagps
from pynmeagps import NMEAReader

from rtkdr.core.types import Fix, GnssFix
from rtkdr.core.units import DEG_TO_RAD, KMH_TO_MPS, KNOT_TO_MPS
from rtkdr.io.errors import ReadReport
from rtkdr.io.readers.context import ReaderContext
from rtkdr.io.readers.framing import Framer, NmeaLine, scan_nmea_line
from rtkdr.io.readers.timebase import day_start_s, nearest_day_time

MAX_PLAUSIBLE_SPEED_MPS = 300.0
"""Above this (1080 km/h) a car's speed over ground is a corrupt field, not a measurement."""
MAX_PLAUSIBLE_STD_M = 1.0e5
"""A GST std beyond 100 km is meaningless (receivers print 99999 for "unknown")."""
MAX_ABS_HEIGHT_M = 1.0e5
MAX_ABS_LAT_DEG = 90.0
MAX_ABS_LON_DEG = 180.0
TOD_KEY_DECIMALS = 3
"""Time-of-day keys are rounded to 1 ms so '103607.00' and '103607.000' are one epoch."""

CHUNK_BYTES = 1 << 20
_ANDROID_PREFIX = b"NMEA,"
_ANDROID_MS_RE = re.compile(rb"^,(\d{10,16})")

USED_TYPES = frozenset({"GGA", "GNS", "RMC", "GST", "VTG", "ZDA"})
_PARSE_ERRORS = (
    pynmeagps.NMEAParseError,
    pynmeagps.NMEATypeError,
    pynmeagps.NMEAMessageError,
    ValueError,
    TypeError,
    IndexError,
    OverflowError,
)
# GNS / RMC mode indicator -> GGA quality code.
_MODE_TO_FIX = {
    "A": Fix.SINGLE,
    "D": Fix.DGNSS,
    "P": Fix.DGNSS,
    "R": Fix.RTK_FIXED,
    "F": Fix.RTK_FLOAT,
    "E": Fix.DEAD_RECKONING,
    "M": Fix.MANUAL,
    "S": Fix.SIMULATION,
}
# Best first, for multi-constellation GNS mode strings such as "AANN".
_MODE_RANK = "RFPDAEMS"


def _num(v: object) -> float:
    """A pynmeagps field as float; '' (empty field) -> nan."""
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)):
        return float(v)
    return math.nan


def _tod(v: object) -> float | None:
    """pynmeagps time (datetime.time) -> seconds of day, None if empty."""
    if hasattr(v, "hour"):
        return round(v.hour * 3600.0 + v.minute * 60.0 + v.second + v.microsecond * 1e-6, TOD_KEY_DECIMALS)
    return None


@dataclass
class _Epoch:
    tod: float | None
    line: int
    lat: float = math.nan
    lon: float = math.nan
    height: float = math.nan
    fix: int | None = None
    num_sv: float = math.nan
    hdop: float = math.nan
    pos_source: str = ""
    rmc_lat: float = math.nan
    rmc_lon: float = math.nan
    rmc_fix: int | None = None
    rmc_valid: bool = False
    has_rmc: bool = False
    day_s: float | None = None  # UTC day start from RMC/ZDA
    host_ref_s: float | None = None  # Android host clock
    speed: float = math.nan
    course: float = math.nan
    h_std: float = math.nan
    std_n: float = math.nan
    std_e: float = math.nan


class _NmeaAssembler:
    """Turns parsed sentences into dated GnssFix records (see module docstring)."""

    def __init__(self, name: str, report: ReadReport, context: ReaderContext):
        self.name = name
        self.report = report
        self.context = context
        self.epoch: _Epoch | None = None
        self.last_t: float | None = None
        self.pending: list[_Epoch] = []
        self.context_date_used = False
        self.no_sep_noted = False

    # -- sentence handlers ---------------------------------------------------
    def feed(self, stype: str, addr: str, msg: object, line: int, host_ref_s: float | None) -> Iterator[GnssFix]:
        tod = _tod(getattr(msg, "time", None)) if stype != "VTG" else None
        if stype in ("GGA", "GNS", "RMC", "GST") and tod is None:
            # No time: the sentence cannot be put in an epoch (a GGA without time has no fix either).
            self.report.reject(f"{stype} without time", f"line {line}")
            return
        if tod is not None and (self.epoch is None or self.epoch.tod != tod):
            yield from self.flush()
            self.epoch = _Epoch(tod=tod, line=line)
        if self.epoch is None:
            # VTG before any timed sentence: nothing to attach it to.
            self.report.reject(f"{stype} before the first timed sentence", f"line {line}")
            return
        ep = self.epoch
        if host_ref_s is not None and ep.host_ref_s is None:
            ep.host_ref_s = host_ref_s
        getattr(self, f"_on_{stype.lower()}")(ep, msg, addr, line)

    def _check_latlon(self, lat: float, lon: float, line: int, stype: str) -> bool:
        if math.isnan(lat) or math.isnan(lon):
            return False
        if abs(lat) > MAX_ABS_LAT_DEG or abs(lon) > MAX_ABS_LON_DEG:
            self.report.reject(f"{stype} position out of range", f"line {line}")
            return False
        return True

    def _position(self, ep: _Epoch, addr: str, line: int) -> bool:
        if ep.pos_source:
            self.report.reject("second position sentence in epoch (kept the first)", f"line {line} {addr}")
            return False
        return True

    def _set_height(self, ep: _Epoch, alt: float, sep: float, line: int) -> None:
        if math.isnan(alt):
            return
        if math.isnan(sep):
            if not self.no_sep_noted:
                self.report.note(f"{self.name}: position without geoid separation (line {line}): height left nan")
                self.no_sep_noted = True
            return
        h = alt + sep
        if abs(h) > MAX_ABS_HEIGHT_M:
            self.report.reject("implausible height (field set nan)", f"line {line}")
            return
        ep.height = h

    def _on_gga(self, ep: _Epoch, msg: object, addr: str, line: int) -> None:
        if not self._position(ep, addr, line):
            return
        ep.pos_source = addr
        q = getattr(msg, "quality", "")
        quality = int(q) if isinstance(q, int) and not isinstance(q, bool) else None
        if quality is None or quality not in Fix._value2member_map_:
            self.report.reject("GGA quality missing or unknown", f"line {line}")
            ep.fix = None
            ep.pos_source = addr + "!"  # position sentence seen but unusable
            return
        ep.fix = quality
        lat, lon = _num(getattr(msg, "lat", "")), _num(getattr(msg, "lon", ""))
        if quality != Fix.NONE and self._check_latlon(lat, lon, line, "GGA"):
            ep.lat, ep.lon = lat, lon
        ep.num_sv = self._range(_num(getattr(msg, "numSV", "")), 0.0, 1000.0, "num_sv", line)
        ep.hdop = self._range(_num(getattr(msg, "HDOP", "")), 0.0, 1000.0, "hdop", line)
        self._set_height(ep, _num(getattr(msg, "alt", "")), _num(getattr(msg, "sep", "")), line)

    def _on_gns(self, ep: _Epoch, msg: object, addr: str, line: int) -> None:
        if not self._position(ep, addr, line):
            return
        ep.pos_source = addr
        mode = str(getattr(msg, "posMode", "") or "")
        best = next((m for m in _MODE_RANK if m in mode), None)
        ep.fix = _MODE_TO_FIX[best] if best else Fix.NONE
        lat, lon = _num(getattr(msg, "lat", "")), _num(getattr(msg, "lon", ""))
        if ep.fix != Fix.NONE and self._check_latlon(lat, lon, line, "GNS"):
            ep.lat, ep.lon = lat, lon
        ep.num_sv = self._range(_num(getattr(msg, "numSV", "")), 0.0, 1000.0, "num_sv", line)
        ep.hdop = self._range(_num(getattr(msg, "HDOP", "")), 0.0, 1000.0, "hdop", line)
        self._set_height(ep, _num(getattr(msg, "alt", "")), _num(getattr(msg, "sep", "")), line)

    def _on_rmc(self, ep: _Epoch, msg: object, addr: str, line: int) -> None:
        ep.has_rmc = True
        date = getattr(msg, "date", "")
        if hasattr(date, "year"):
            ep.day_s = day_start_s(date)
        ep.rmc_valid = getattr(msg, "status", "") == "A"
        lat, lon = _num(getattr(msg, "lat", "")), _num(getattr(msg, "lon", ""))
        if ep.rmc_valid and self._check_latlon(lat, lon, line, "RMC"):
            ep.rmc_lat, ep.rmc_lon = lat, lon
        mode = str(getattr(msg, "posMode", "") or "")
        ep.rmc_fix = _MODE_TO_FIX.get(mode[:1], Fix.SINGLE) if ep.rmc_valid else Fix.NONE
        spd = _num(getattr(msg, "spd", ""))
        if not math.isnan(spd):
            ep.speed = self._range(spd * KNOT_TO_MPS, 0.0, MAX_PLAUSIBLE_SPEED_MPS, "speed", line)
        cog = _num(getattr(msg, "cog", ""))
        if not math.isnan(cog):
            ep.course = self._range(cog, 0.0, 360.0, "course", line) * DEG_TO_RAD

    def _on_vtg(self, ep: _Epoch, msg: object, addr: str, line: int) -> None:
        sogk, sogn = _num(getattr(msg, "sogk", "")), _num(getattr(msg, "sogn", ""))
        spd = sogk * KMH_TO_MPS if not math.isnan(sogk) else sogn * KNOT_TO_MPS
        if math.isnan(ep.speed) and not math.isnan(spd):
            ep.speed = self._range(spd, 0.0, MAX_PLAUSIBLE_SPEED_MPS, "speed", line)
        cog = _num(getattr(msg, "cogt", ""))
        if math.isnan(ep.course) and not math.isnan(cog):
            ep.course = self._range(cog, 0.0, 360.0, "course", line) * DEG_TO_RAD

    def _on_gst(self, ep: _Epoch, msg: object, addr: str, line: int) -> None:
        slat = self._range(_num(getattr(msg, "stdLat", "")), 0.0, MAX_PLAUSIBLE_STD_M, "std", line)
        slon = self._range(_num(getattr(msg, "stdLong", "")), 0.0, MAX_PLAUSIBLE_STD_M, "std", line)
        ep.std_n, ep.std_e = slat, slon
        ep.h_std = math.hypot(slat, slon)

    def _on_zda(self, ep: _Epoch, msg: object, addr: str, line: int) -> None:
        d, m, y = (getattr(msg, k, "") for k in ("day", "month", "year"))
        if all(isinstance(v, int) and not isinstance(v, bool) for v in (d, m, y)):
            try:
                ep.day_s = day_start_s(dt.date(y, m, d))
            except ValueError:
                self.report.reject("ZDA impossible date", f"line {line}")

    def _range(self, v: float, lo: float, hi: float, what: str, line: int) -> float:
        if math.isnan(v):
            return v
        if not (lo <= v <= hi):
            self.report.reject(f"implausible {what} (field set nan)", f"line {line}")
            return math.nan
        return v

    # -- epochs ------------------------------------------------------------
    def _record(self, ep: _Epoch, t: float) -> GnssFix | None:
        if ep.pos_source and not ep.pos_source.endswith("!"):
            fix, lat, lon, height = ep.fix, ep.lat, ep.lon, ep.height
        elif ep.has_rmc and not ep.pos_source:
            fix, lat, lon, height = ep.rmc_fix, ep.rmc_lat, ep.rmc_lon, math.nan
        else:
            if not ep.pos_source:
                self.report.reject("epoch without position sentence", f"line {ep.line}")
            return None  # an unusable GGA was already counted
        if fix == Fix.NONE or fix is None:
            self.report.reject("no fix", f"line {ep.line}")
            return None
        if math.isnan(lat) or math.isnan(lon):
            self.report.reject("fix without position", f"line {ep.line}")
            return None
        return GnssFix(
            t_s=t, lat_deg=lat, lon_deg=lon, height_m=height, fix=int(fix), h_std_m=ep.h_std,
            std_north_m=ep.std_n, std_east_m=ep.std_e, num_sv=ep.num_sv, hdop=ep.hdop,
            speed_mps=ep.speed, course_rad=ep.course,
        )

    def _date(self, ep: _Epoch) -> float | None:
        assert ep.tod is not None
        if ep.day_s is not None:
            return ep.day_s + ep.tod
        if self.last_t is not None:
            return nearest_day_time(ep.tod, self.last_t)
        if ep.host_ref_s is not None:
            return nearest_day_time(ep.tod, ep.host_ref_s)
        if self.context.date is not None:
            self.context_date_used = True
            return day_start_s(self.context.date) + ep.tod
        return None

    def flush(self) -> Iterator[GnssFix]:
        ep, self.epoch = self.epoch, None
        if ep is None:
            return
        t = self._date(ep)
        if t is None:
            self.pending.append(ep)
            return
        if self.pending:
            # Date the waiting epochs backwards from this one (midnight-safe).
            ref = t
            dated: list[tuple[_Epoch, float]] = []
            for p in reversed(self.pending):
                assert p.tod is not None
                ref = nearest_day_time(p.tod, ref)
                dated.append((p, ref))
            self.pending = []
            for p, tp in reversed(dated):
                rec = self._record(p, tp)
                if rec is not None:
                    self.report.accept("gnss")
                    yield rec
        self.last_t = t
        rec = self._record(ep, t)
        if rec is not None:
            self.report.accept("gnss")
            yield rec

    def finish(self) -> Iterator[GnssFix]:
        yield from self.flush()
        if self.pending:
            for p in self.pending:
                self.report.reject("no date (no RMC/ZDA and no ReaderContext.date)", f"line {p.line}")
            self.report.note(
                f"{self.name}: {len(self.pending)} epochs could not be dated: give ReaderContext(date=...)"
                " or [gnss] date in drive.toml"
            )
            self.pending = []


def parsed_sentences(scan: NmeaLine, report: ReadReport, where: str) -> Iterator[tuple[str, str, Any]]:
    """(sentence type, address, pynmeagps message) of each used sentence of a scanned line; the rest counted.

    The line's own problem (junk, a truncated sentence) and every bad
    checksum or unparseable sentence is rejected at ``where``; every valid
    sentence is counted as ``nmea <ADDR>``. Shared by :func:`read_nmea` and
    the live stream parser, so a recording reads as the stream did.
    """
    if scan.problem:
        report.reject(scan.problem, where)
    for s in scan.sentences:
        if not s.ok:
            report.reject("bad checksum", where)
            continue
        addr = s.address.decode("ascii")
        report.accept(f"nmea {addr}")
        stype = addr[2:] if len(addr) == 5 else ""
        if stype not in USED_TYPES:
            continue
        try:
            msg = NMEAReader.parse(s.raw + b"\r\n", validate=0)
        except _PARSE_ERRORS as exc:
            report.reject(f"unparseable {stype}", f"{where}: {str(exc)[:60]}")
            continue
        if msg is None:
            report.reject(f"unparseable {stype}", where)
            continue
        yield stype, addr, msg


def _lines(stream: IO[bytes]) -> Iterator[bytes]:
    """The stream's lines (each with its ``\\n``), cut by the shared framer."""
    framer = Framer(kinds=("nmea",))
    while chunk := stream.read(CHUNK_BYTES):
        for frame in framer.feed(chunk):
            yield frame.data
    for frame in framer.finish():
        yield frame.data


def read_nmea(stream: IO[bytes], *, name: str, report: ReadReport, context: ReaderContext) -> Iterator[GnssFix]:
    """Yield GnssFix records (UTC unix ``t_s``, degrees, metres, m/s, radians) from NMEA bytes."""
    asm = _NmeaAssembler(name, report, context)
    for line_no, line in enumerate(_lines(stream), start=1):
        scan = scan_nmea_line(line)
        host_ref_s = None
        if scan.sentences and line.startswith(_ANDROID_PREFIX):
            mm = _ANDROID_MS_RE.match(line, scan.sentences[-1].end)
            if mm:
                host_ref_s = int(mm.group(1)) / 1000.0
        for stype, addr, msg in parsed_sentences(scan, report, f"line {line_no}"):
            yield from asm.feed(stype, addr, msg, line_no, host_ref_s)
    yield from asm.finish()
    if asm.context_date_used:
        report.note(f"{name}: date from ReaderContext.date (no RMC/ZDA date before the first epoch)")


# Public for incremental parsing (rtkdr.live.stream_nmea feeds a live byte stream
# line by line through the same framing, parsed_sentences and epoch assembly as read_nmea).
NmeaAssembler = _NmeaAssembler

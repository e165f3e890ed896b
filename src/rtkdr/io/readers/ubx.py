"""u-blox UBX reader: NAV-PVT / NAV-HPPOSLLH / NAV-STATUS / NAV-TIMEGPS -> GnssFix, ESF-MEAS -> ticks, speed, IMU.

Framing is our own (io/readers/framing.py, shared with the live stream
parser: sync ``B5 62``, class, id, length, payload, Fletcher checksum) so
every byte is accounted for: frames with a bad checksum, NMEA
sentences interleaved in the stream (read those with ``kind="nmea"``) and
other junk are counted in the report; a frame cut off by the end of the file
is counted too. NAV messages are parsed with pyubx2; ESF-MEAS is decoded
here because its 24-bit data fields are signed two's complement and need
sign extension.

NAV epochs are grouped by iTOW. Fix code: carrSoln 2 -> RTK fixed (4),
1 -> float (5); else diffSoln -> DGNSS (2); fixType 2/3/4 -> single (1),
1 -> dead reckoning (6); no gnssFixOk / fixType 0 or 5 / invalidLlh -> no fix
(counted, not yielded). Time: NAV-PVT's UTC date/time + nano when valid,
else iTOW + GPS week (from NAV-TIMEGPS or an earlier NAV-PVT) - leap seconds
(NAV-TIMEGPS leapS, ReaderContext.leap_seconds, or the table). h_std_m =
hAcc (HPPOSLLH's when present); speed/course from velN/velE.

ESF-MEAS data types (u-blox interface description): 5 gyro z, 13 gyro y,
14 gyro x (2^-12 deg/s), 16/17/18 acc x/y/z (2^-10 m/s^2), 6/7/8/9 wheel
ticks FL/FR/RL/RR (23-bit count, bit 23 = backward), 11 speed (1e-3 m/s,
signed). u-blox sensor axes are x forward, y right, z down; they are turned
into the ISO 8855 vehicle frame (y left, z up) by negating y and z. The
ESF timeTag is the receiver's millisecond clock: it is put on UTC with an
offset fixed at the first NAV epoch that precedes ESF data (so accurate to
about one navigation period; the offset is reported in the notes).
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from typing import IO

from pyubx2 import UBXReader
from pyubx2.exceptions import UBXMessageError, UBXParseError, UBXTypeError

from rtkdr.core.types import Fix, GnssFix, Imu, WheelSpeed, WheelTicks
from rtkdr.core.units import DEG_TO_RAD, MM_TO_M, MS_TO_S, NS_TO_S
from rtkdr.io.errors import ReadReport
from rtkdr.io.readers.context import ReaderContext
from rtkdr.io.readers.framing import BadFrame, Frame, Framer, Truncated, UbxFrame
from rtkdr.io.readers.timebase import (
    gps_to_utc_s,
    gps_week_of,
    gps_week_tow_to_gps_s,
    utc_from_calendar,
    utc_to_gps_s,
)

CHUNK_BYTES = 1 << 20
NMEA_IN_UBX = "NMEA sentence in UBX stream (read with kind='nmea')"  # the skip reason (rawlogs reads them when no NAV fix)
HALF_WEEK_MS = 302_400_000
MIN_COURSE_SPEED_MPS = 0.3

NAV_PVT = (0x01, 0x07)
NAV_HPPOSLLH = (0x01, 0x14)
NAV_STATUS = (0x01, 0x03)
NAV_TIMEGPS = (0x01, 0x20)
ESF_MEAS = (0x10, 0x02)
NAV_MESSAGES = {NAV_PVT, NAV_HPPOSLLH, NAV_STATUS, NAV_TIMEGPS}

# ESF-MEAS data types and scale factors (u-blox ZED-F9R / NEO-M8U interface description).
ESF_GYRO_Z, ESF_WT_FL, ESF_WT_FR, ESF_WT_RL, ESF_WT_RR, ESF_SINGLE_TICK, ESF_SPEED, ESF_GYRO_TEMP = 5, 6, 7, 8, 9, 10, 11, 12
ESF_GYRO_Y, ESF_GYRO_X, ESF_ACC_X, ESF_ACC_Y, ESF_ACC_Z = 13, 14, 16, 17, 18
GYRO_LSB_DPS = 2.0**-12
ACC_LSB_MPS2 = 2.0**-10
SPEED_LSB_MPS = 1e-3
DATA_FIELD_BITS = 24
DATA_FIELD_MASK = (1 << DATA_FIELD_BITS) - 1
TICK_COUNT_MASK = (1 << 23) - 1
TICK_BACKWARD_BIT = 1 << 23
ESF_NUM_MEAS_SHIFT, ESF_NUM_MEAS_MASK = 11, 0x1F
ESF_CALIB_TTAG_VALID_BIT = 1 << 3
ESF_FIXED_LEN = 8
# u-blox FRD -> ISO 8855 FLU: y and z change sign, for specific force and rates alike.
_IMU_AXIS = {
    ESF_GYRO_X: ("gyro_x_rps", GYRO_LSB_DPS * DEG_TO_RAD),
    ESF_GYRO_Y: ("gyro_y_rps", -GYRO_LSB_DPS * DEG_TO_RAD),
    ESF_GYRO_Z: ("gyro_z_rps", -GYRO_LSB_DPS * DEG_TO_RAD),
    ESF_ACC_X: ("acc_x_mps2", ACC_LSB_MPS2),
    ESF_ACC_Y: ("acc_y_mps2", -ACC_LSB_MPS2),
    ESF_ACC_Z: ("acc_z_mps2", -ACC_LSB_MPS2),
}
_WHEEL_TYPES = (ESF_WT_FL, ESF_WT_FR, ESF_WT_RL, ESF_WT_RR)
_NMEA_RE = re.compile(rb"\$[A-Z][A-Z0-9]{1,9},[\x20-\x7e]*?\*[0-9A-Fa-f]{2}")
_PARSE_ERRORS = (UBXParseError, UBXTypeError, UBXMessageError, ValueError, struct.error, IndexError, TypeError)


def sign_extend_24(v: int) -> int:
    """24-bit two's complement -> Python int."""
    v &= DATA_FIELD_MASK
    return v - (1 << DATA_FIELD_BITS) if v & (1 << (DATA_FIELD_BITS - 1)) else v


def _chunks(stream: IO[bytes]) -> Iterator[Frame]:
    """The stream's UBX frames and the bytes between them, cut by the shared push framer."""
    framer = Framer(kinds=("ubx",))
    while chunk := stream.read(CHUNK_BYTES):
        yield from framer.feed(chunk)
    yield from framer.finish()


def _frames(stream: IO[bytes], report: ReadReport) -> Iterator[tuple[int, int, bytes, bytes, int]]:
    """(class, id, payload, raw frame, file offset) for each checksum-valid frame; junk counted."""
    junk = bytearray()
    junk_at = 0

    def flush_junk() -> None:
        if not junk:
            return
        data = bytes(junk)
        for m in _NMEA_RE.finditer(data):
            report.reject(NMEA_IN_UBX, f"byte {junk_at + m.start()}")
        rest = _NMEA_RE.sub(b"", data)
        if rest.strip(b"\r\n\x00 "):
            report.reject("non-UBX bytes", f"byte {junk_at} ({len(rest)} bytes)")
        junk.clear()

    for frame in _chunks(stream):
        if isinstance(frame, UbxFrame):
            flush_junk()
            cls, mid = frame.key
            yield cls, mid, frame.payload, frame.raw, frame.offset
            continue
        if isinstance(frame, Truncated):
            flush_junk()
            report.reject("truncated UBX frame at end of file", f"byte {frame.offset}")
            continue
        if isinstance(frame, BadFrame):
            report.reject("bad UBX checksum (or a false sync in junk)", f"byte {frame.offset}")
        # junk between frames (and the sync byte of a bad frame): judged as a whole at the next frame
        if not junk:
            junk_at = frame.offset
        junk += frame.data
    flush_junk()


def _fix_code(fix_type: int, fix_ok: bool, diff: bool, carr: int) -> int:
    if not fix_ok or fix_type in (0, 5):
        return Fix.NONE
    if carr == 2:
        return Fix.RTK_FIXED
    if carr == 1:
        return Fix.RTK_FLOAT
    if fix_type == 1:
        return Fix.DEAD_RECKONING
    if diff:
        return Fix.DGNSS
    return Fix.SINGLE


@dataclass
class _NavEpoch:
    itow_ms: int
    where: str
    t_utc: float | None = None
    lat: float = math.nan
    lon: float = math.nan
    height: float = math.nan
    h_acc: float = math.nan
    fix: int | None = None
    num_sv: float = math.nan
    speed: float = math.nan
    course: float = math.nan
    has_pos: bool = False
    hp: tuple[float, float, float, float] | None = None


class _UbxState:
    def __init__(self, name: str, report: ReadReport, context: ReaderContext):
        self.name, self.report, self.context = name, report, context
        self.epoch: _NavEpoch | None = None
        self.week: int | None = None
        self.last_itow: int | None = None
        self.leap: int | None = context.leap_seconds
        self.esf_offset_s: float | None = None
        self.last_nav_t: float | None = None
        self.esf_pending: list[tuple[int, bytes, str]] = []

    # -- NAV ---------------------------------------------------------------
    def nav(self, key: tuple[int, int], raw: bytes, where: str) -> Iterator[GnssFix]:
        try:
            msg = UBXReader.parse(raw)
        except _PARSE_ERRORS as exc:
            self.report.reject(f"unparseable {'NAV-%02X' % key[1]}", f"{where}: {str(exc)[:60]}")
            return
        itow = int(getattr(msg, "iTOW", -1))
        if key == NAV_TIMEGPS:
            if getattr(msg, "weekValid", 0) and getattr(msg, "towValid", 0):
                self.week = int(msg.week)
            if getattr(msg, "leapSValid", 0) and self.context.leap_seconds is None:
                self.leap = int(msg.leapS)
            return
        if self.epoch is None or self.epoch.itow_ms != itow:
            yield from self.flush()
            self.epoch = _NavEpoch(itow_ms=itow, where=where)
        ep = self.epoch
        if key == NAV_PVT:
            self._pvt(ep, msg)
        elif key == NAV_HPPOSLLH:
            if not getattr(msg, "invalidLlh", 0):
                # pyubx2 has already added the high-precision parts (lat/lon deg, height and hAcc mm).
                ep.hp = (float(msg.lat), float(msg.lon), float(msg.height) * MM_TO_M, float(msg.hAcc) * MM_TO_M)
        elif key == NAV_STATUS and ep.fix is None:
            ep.fix = _fix_code(int(msg.gpsFix), bool(msg.gpsFixOk), bool(msg.diffSoln), int(getattr(msg, "carrSoln", 0)))

    def _pvt(self, ep: _NavEpoch, msg: object) -> None:
        g = lambda k, d=0: getattr(msg, k, d)  # noqa: E731
        if g("validDate") and g("validTime"):
            try:
                t = utc_from_calendar(int(g("year")), int(g("month")), int(g("day")), int(g("hour")),
                                      int(g("min")), float(g("second"))) + int(g("nano")) * NS_TO_S
                ep.t_utc = t
                if g("fullyResolved") or self.week is None:
                    self.week = gps_week_of(utc_to_gps_s(t, self.leap))
            except (ValueError, OverflowError):
                self.report.reject("NAV-PVT impossible date", ep.where)
        ep.fix = _fix_code(int(g("fixType")), bool(g("gnssFixOk")), bool(g("diffSoln")), int(g("carrSoln")))
        if g("invalidLlh"):
            ep.fix = Fix.NONE
        ep.lat, ep.lon = float(g("lat", math.nan)), float(g("lon", math.nan))
        ep.height = float(g("height", math.nan)) * MM_TO_M
        ep.h_acc = float(g("hAcc", math.nan)) * MM_TO_M
        ep.num_sv = float(g("numSV", math.nan))
        vn, ve = float(g("velN", math.nan)) * MM_TO_M, float(g("velE", math.nan)) * MM_TO_M
        ep.speed = math.hypot(vn, ve)
        ep.course = math.atan2(ve, vn) % (2 * math.pi) if ep.speed > MIN_COURSE_SPEED_MPS else math.nan
        ep.has_pos = True

    def _epoch_time(self, ep: _NavEpoch) -> float | None:
        if ep.t_utc is not None:
            return ep.t_utc
        if self.week is None:
            return None
        week = self.week
        if self.last_itow is not None and ep.itow_ms < self.last_itow - HALF_WEEK_MS:
            week += 1  # iTOW wrapped: a new GPS week began
            self.week = week
        return gps_to_utc_s(gps_week_tow_to_gps_s(week, ep.itow_ms * MS_TO_S), self.leap)

    def flush(self) -> Iterator[GnssFix]:
        ep, self.epoch = self.epoch, None
        if ep is None:
            return
        t = self._epoch_time(ep)
        self.last_itow = ep.itow_ms
        if t is None:
            self.report.reject("no GPS week known (no valid NAV-PVT date or NAV-TIMEGPS yet)", ep.where)
            return
        self.last_nav_t = t
        yield from self._anchor_esf()
        if not ep.has_pos and ep.hp is None:
            self.report.reject("NAV epoch without position (NAV-STATUS only)", ep.where)
            return
        fix = ep.fix if ep.fix is not None else Fix.SINGLE
        if fix == Fix.NONE:
            self.report.reject("no fix", ep.where)
            return
        lat, lon, h, hacc = ep.hp if ep.hp is not None else (ep.lat, ep.lon, ep.height, ep.h_acc)
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
            self.report.reject("position out of range", ep.where)
            return
        self.report.accept("gnss")
        yield GnssFix(t_s=t, lat_deg=lat, lon_deg=lon, height_m=h, fix=int(fix), h_std_m=hacc,
                      num_sv=ep.num_sv, speed_mps=ep.speed, course_rad=ep.course)

    # -- ESF ---------------------------------------------------------------
    def esf(self, payload: bytes, where: str) -> Iterator[WheelTicks | WheelSpeed | Imu]:
        if len(payload) < ESF_FIXED_LEN:
            self.report.reject("ESF-MEAS too short", where)
            return
        time_tag, flags, _id = struct.unpack_from("<IHH", payload)
        n = (flags >> ESF_NUM_MEAS_SHIFT) & ESF_NUM_MEAS_MASK
        calib = 4 if flags & ESF_CALIB_TTAG_VALID_BIT else 0
        if len(payload) != ESF_FIXED_LEN + 4 * n + calib:
            self.report.reject("ESF-MEAS length does not match numMeas", where)
            return
        if self.esf_offset_s is None:
            # Wait for the NAV epoch in progress (or the next one) to give the time anchor.
            self.esf_pending.append((time_tag, payload, where))
            return
        yield from self._esf_records(time_tag, payload, where)

    def _anchor_esf(self) -> Iterator[WheelTicks | WheelSpeed | Imu]:
        if self.esf_offset_s is not None or not self.esf_pending or self.last_nav_t is None:
            return
        self.esf_offset_s = self.last_nav_t - self.esf_pending[0][0] * MS_TO_S
        self.report.note(f"{self.name}: ESF-MEAS timeTag -> UTC offset {self.esf_offset_s:.3f} s "
                         "(fixed at the NAV epoch around the first ESF data)")
        pending, self.esf_pending = self.esf_pending, []
        for tt, pl, wh in pending:
            yield from self._esf_records(tt, pl, wh)

    def _esf_records(self, time_tag: int, payload: bytes, where: str) -> Iterator[WheelTicks | WheelSpeed | Imu]:
        assert self.esf_offset_s is not None
        t = self.esf_offset_s + time_tag * MS_TO_S
        n = (len(payload) - ESF_FIXED_LEN) // 4
        imu: dict[str, float] = {}
        ticks: dict[int, int] = {}
        backward = False
        for k in range(n):
            (word,) = struct.unpack_from("<I", payload, ESF_FIXED_LEN + 4 * k)
            field, dtype = word & DATA_FIELD_MASK, (word >> DATA_FIELD_BITS) & 0x3F
            if dtype in _IMU_AXIS:
                name, scale = _IMU_AXIS[dtype]
                imu[name] = sign_extend_24(field) * scale
            elif dtype in _WHEEL_TYPES:
                ticks[dtype] = field & TICK_COUNT_MASK
                backward |= bool(field & TICK_BACKWARD_BIT)
            elif dtype == ESF_SPEED:
                v = sign_extend_24(field) * SPEED_LSB_MPS
                self.report.accept("wheels")
                yield WheelSpeed(t, v, v < 0)
            elif dtype in (ESF_GYRO_TEMP, 0):
                continue  # temperature / "no data": nothing rtkdr uses
            else:
                self.report.reject(f"ESF-MEAS data type {dtype} not used", where)
        if ticks:
            if len(ticks) == len(_WHEEL_TYPES):
                self.report.accept("wheels")
                yield WheelTicks(t, *(float(ticks[w]) for w in _WHEEL_TYPES), reverse=backward)
            else:
                self.report.reject("ESF-MEAS with fewer than four wheel-tick fields", where)
        if imu:
            self.report.accept("imu")
            yield Imu(t, **imu)

    def finish(self) -> Iterator[GnssFix]:
        yield from self.flush()
        for _tt, _pl, wh in self.esf_pending:
            self.report.reject("ESF-MEAS without any NAV time to anchor it", wh)
        self.esf_pending = []


def read_ubx(stream: IO[bytes], *, name: str, report: ReadReport,
             context: ReaderContext) -> Iterator[GnssFix | WheelTicks | WheelSpeed | Imu]:
    """Yield GnssFix (UTC unix t_s, deg, m, m/s, rad), WheelTicks, WheelSpeed and Imu (vehicle frame, SI)."""
    st = _UbxState(name, report, context)
    for cls, mid, payload, raw, offset in _frames(stream, report):
        key = (cls, mid)
        report.accept("ubx frames")
        where = f"byte {offset}"
        if key in NAV_MESSAGES:
            yield from st.nav(key, raw, where)
        elif key == ESF_MEAS:
            yield from st.esf(payload, where)
    yield from st.finish()


# Public for incremental parsing (rtkdr.live.stream_nmea frames a live byte stream
# itself and hands NAV/ESF frames to the same epoch state as read_ubx).
UbxState = _UbxState

"""RTKLIB solution files (.pos): lat/lon/height or x/y/z-ecef, both time formats, GPST/UTC.

Layout: ``%`` header lines, the last of which names the columns and the time
system (``%  GPST  latitude(deg) longitude(deg) height(m) Q ns sdn(m) ...``),
then one line per epoch. The time is either ``YYYY/MM/DD HH:MM:SS.sss`` or
``WWWW SSSSSS.sss`` (GPS week, seconds of week), in GPST, UTC or JST as the
header says (``ReaderContext.pos_time_system`` when it does not). Times are
returned as UTC unix seconds (GPST - leap seconds).

Q (RTKLIB solution status) -> fix code: 1 fix -> 4, 2 float -> 5, 3 sbas -> 2,
4 dgps -> 2, 5 single -> 1, 6 ppp -> 1; ``h_std_m = hypot(sdn, sde)``; vn/ve
(when the file has velocities) -> speed and compass course (course only
above MIN_COURSE_SPEED_MPS, below which it is noise).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from typing import IO

import numpy as np

from rtkdr.core.types import Fix, GnssFix
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.readers.context import ReaderContext
from rtkdr.io.readers.timebase import SECONDS_PER_WEEK, gps_to_utc_s, gps_week_tow_to_gps_s, utc_from_calendar

Q_TO_FIX = {1: Fix.RTK_FIXED, 2: Fix.RTK_FLOAT, 3: Fix.DGNSS, 4: Fix.DGNSS, 5: Fix.SINGLE, 6: Fix.SINGLE}
MIN_COURSE_SPEED_MPS = 0.3
"""Below this the course from RTK velocity (cm/s noise) is meaningless: nan."""
JST_MINUS_UTC_S = 9 * 3600.0
MAX_GPS_WEEK = 10000
MAX_ABS_LAT_DEG = 90.0
MAX_ABS_LON_DEG = 180.0
MAX_ABS_HEIGHT_M = 1.0e5
MAX_PLAUSIBLE_SPEED_MPS = 300.0
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

# Columns RTKLIB writes when its header is switched off (lat/lon/height, with velocity).
DEFAULT_LLH_COLUMNS = (
    "latitude(deg)", "longitude(deg)", "height(m)", "Q", "ns", "sdn(m)", "sde(m)", "sdu(m)",
    "sdne(m)", "sdeu(m)", "sdun(m)", "age(s)", "ratio", "vn(m/s)", "ve(m/s)", "vu(m/s)",
    "sdvn", "sdve", "sdvu", "sdvne", "sdveu", "sdvun",
)
_TIME_SYSTEMS = ("GPST", "UTC", "JST")
_CAL_RE = re.compile(r"^(\d{4})/(\d{1,2})/(\d{1,2})$")
_HMS_RE = re.compile(r"^(\d{1,2}):(\d{1,2}):(\d{1,2}(?:\.\d*)?)$")


def ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """WGS84 ECEF [m] -> (lat [deg], lon [deg], ellipsoidal height [m]) (Bowring + 3 iterations)."""
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    lat = math.atan2(z, p * (1.0 - WGS84_E2))
    h = 0.0
    for _ in range(5):
        n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * math.sin(lat) ** 2)
        h = p / math.cos(lat) - n if abs(lat) < math.pi / 4 else z / math.sin(lat) - n * (1.0 - WGS84_E2)
        lat = math.atan2(z, p * (1.0 - WGS84_E2 * n / (n + h)))
    return math.degrees(lat), math.degrees(lon), h


def _enu_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    la, lo = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl, so, co = math.sin(la), math.cos(la), math.sin(lo), math.cos(lo)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


def _signed_sq(v: float) -> float:
    """RTKLIB writes off-diagonal covariances as sign(c) * sqrt(|c|)."""
    return math.copysign(v * v, v)


class _PosHeader:
    def __init__(self) -> None:
        self.columns: tuple[str, ...] | None = None
        self.time_system: str | None = None
        self.geodetic_height = False


def read_pos(stream: IO[bytes], *, name: str, report: ReadReport, context: ReaderContext) -> Iterator[GnssFix]:
    """Yield GnssFix records (UTC unix t_s, deg, m, m/s, rad) from an RTKLIB .pos file."""
    hdr = _PosHeader()
    idx: dict[str, int] = {}
    time_system = "GPST"
    layout_fixed = False
    for line_no, raw in enumerate(stream, start=1):
        if raw.lstrip().startswith(b"%"):
            _header_line(raw.decode("latin-1").strip(), hdr)  # comments may carry any bytes
            continue
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            report.reject("non-ASCII line", f"line {line_no}")
            continue
        if not line:
            continue
        if not layout_fixed:
            # First data line: fix the layout and the time system.
            layout_fixed = True
            cols = hdr.columns if hdr.columns is not None else DEFAULT_LLH_COLUMNS
            if hdr.columns is None:
                report.note(f"{name}: no column header; assuming RTKLIB's lat/lon/height layout")
            idx = {c: i for i, c in enumerate(cols)}
            if not ({"latitude(deg)", "longitude(deg)"} <= idx.keys() or {"x-ecef(m)", "y-ecef(m)", "z-ecef(m)"} <= idx.keys()):
                raise DriveFormatError(
                    name, f"unsupported .pos layout (columns {', '.join(cols[:4])}...): need latitude(deg)/longitude(deg) "
                    "or x/y/z-ecef(m) (set RTKLIB 'lat/lon format' to ddd.ddddddd)", line=line_no)
            time_system = _resolve_time_system(hdr.time_system, context, name, line_no, report)
            if hdr.geodetic_height:
                report.note(f"{name}: heights are geodetic (above the geoid), not ellipsoidal: height left nan")
        rec = _data_line(line, line_no, idx, time_system, hdr.geodetic_height, report, context)
        if rec is not None:
            report.accept("gnss")
            yield rec


def _header_line(line: str, hdr: _PosHeader) -> None:
    body = line[1:].strip()
    if "height=" in body and "geodetic" in body:
        hdr.geodetic_height = True
    tokens = body.split()
    if tokens and tokens[0] in _TIME_SYSTEMS and len(tokens) > 3:
        hdr.time_system = tokens[0]
        hdr.columns = tuple(tokens[1:])


def _resolve_time_system(header: str | None, context: ReaderContext, name: str, line_no: int, report: ReadReport) -> str:
    ctx = context.pos_time_system
    if header is not None and ctx is not None and header != ctx:
        raise DriveFormatError(name, f"header says times are {header} but pos_time_system = {ctx}", line=line_no)
    if header is not None:
        return header
    if ctx is not None:
        return ctx
    report.note(f"{name}: time system not in the header and not given: assuming GPST (RTKLIB's default)")
    return "GPST"


def _data_line(line: str, line_no: int, idx: dict[str, int], ts: str, geodetic: bool,
               report: ReadReport, context: ReaderContext) -> GnssFix | None:
    where = f"line {line_no}"
    tok = line.split()
    ncols = len(idx)
    # Two time tokens, then the columns; RTKLIB may omit trailing velocity columns.
    if len(tok) < 2 + min(ncols, 5) or len(tok) > 2 + ncols:
        report.reject("wrong number of fields", where)
        return None
    t = _parse_time(tok[0], tok[1], ts, context)
    if t is None:
        report.reject("unparseable time", where)
        return None
    vals = tok[2:]
    try:
        num = [float(v) for v in vals]
    except ValueError:
        report.reject("unparseable number", where)
        return None
    if not all(math.isfinite(v) for v in num):
        report.reject("non-finite value", where)
        return None

    def col(name: str) -> float:
        i = idx.get(name)
        return num[i] if i is not None and i < len(num) else math.nan

    q = col("Q")
    if not math.isfinite(q):  # the header names no Q column (or the line is too short for it)
        report.reject("no Q (solution quality) field", where)
        return None
    if q != int(q) or int(q) not in Q_TO_FIX:
        report.reject("no solution (Q=0)" if q == 0 else "unknown Q", where)
        return None
    fix = Q_TO_FIX[int(q)]
    if "latitude(deg)" in idx:
        lat, lon, h = col("latitude(deg)"), col("longitude(deg)"), col("height(m)")
        sdn, sde = col("sdn(m)"), col("sde(m)")
        vn, ve = col("vn(m/s)"), col("ve(m/s)")
    else:
        x, y, z = col("x-ecef(m)"), col("y-ecef(m)"), col("z-ecef(m)")
        if math.hypot(x, y, z) < WGS84_A_M / 2:
            report.reject("ECEF position not on Earth", where)
            return None
        lat, lon, h = ecef_to_geodetic(x, y, z)
        rot = _enu_rotation(lat, lon)
        sx, sy, sz = col("sdx(m)"), col("sdy(m)"), col("sdz(m)")
        cxy, cyz, czx = (_signed_sq(col(c)) for c in ("sdxy(m)", "sdyz(m)", "sdzx(m)"))
        cov = np.array([[sx * sx, cxy, czx], [cxy, sy * sy, cyz], [czx, cyz, sz * sz]])
        enu = rot @ cov @ rot.T
        sde, sdn = math.sqrt(max(enu[0, 0], 0.0)), math.sqrt(max(enu[1, 1], 0.0))
        v = np.array([col("vx-ecef(m/s)"), col("vy-ecef(m/s)"), col("vz-ecef(m/s)")])
        ve, vn = (rot @ v)[:2] if np.all(np.isfinite(v)) else (math.nan, math.nan)
    if not (abs(lat) <= MAX_ABS_LAT_DEG and abs(lon) <= MAX_ABS_LON_DEG):
        report.reject("position out of range", where)
        return None
    if geodetic or abs(h) > MAX_ABS_HEIGHT_M:
        if not geodetic:
            report.reject("implausible height (field set nan)", where)
        h = math.nan
    speed = math.hypot(vn, ve)
    if speed > MAX_PLAUSIBLE_SPEED_MPS:
        report.reject("implausible speed (field set nan)", where)
        speed = math.nan
    course = math.atan2(ve, vn) % (2.0 * math.pi) if speed > MIN_COURSE_SPEED_MPS else math.nan
    return GnssFix(
        t_s=t, lat_deg=lat, lon_deg=lon, height_m=h, fix=int(fix), h_std_m=math.hypot(sdn, sde),
        std_north_m=sdn, std_east_m=sde, num_sv=col("ns"), speed_mps=speed, course_rad=course,
    )


def _parse_time(a: str, b: str, ts: str, context: ReaderContext) -> float | None:
    """Two time tokens in time system ``ts`` -> UTC unix seconds (None if malformed)."""
    try:
        m = _CAL_RE.match(a)
        if m:
            hm = _HMS_RE.match(b)
            if not hm:
                return None
            t = utc_from_calendar(int(m[1]), int(m[2]), int(m[3]), int(hm[1]), int(hm[2]), float(hm[3]))
        elif a.isdigit():
            week, tow = int(a), float(b)
            if week > MAX_GPS_WEEK or not (0.0 <= tow < SECONDS_PER_WEEK):
                return None
            t = gps_week_tow_to_gps_s(week, tow)
        else:
            return None
    except (ValueError, OverflowError):
        return None
    if ts == "GPST":
        return gps_to_utc_s(t, context.leap_seconds)
    if ts == "JST":
        return t - JST_MINUS_UTC_S
    return t

"""Time bases: GPS time, UTC, leap seconds and NMEA dates, all to UTC unix seconds.

Every stream rtkdr reads is put on one clock, ``t_s`` = UTC unix seconds
(see :mod:`rtkdr`). Receivers speak other clocks:

* GPS time (GPST): a continuous count from 1980-01-06 00:00:00 UTC, given as
  (week, seconds of week) or as a calendar date "in GPST" (RTKLIB .pos). It runs
  ahead of UTC by the leap seconds inserted since 1980 (18 s since 2017-01-01).
* NMEA: UTC time of day only; the date comes from RMC (or ZDA), from the
  caller (``ReaderContext.date``), or from a host clock stamp (Android
  GnssLogger lines), and rolls over at midnight.

"Unix seconds" here ignore leap seconds, exactly as POSIX and Python's
``calendar.timegm`` do, so UTC calendar fields map 1:1 to ``t_s``.
"""

from __future__ import annotations

import bisect
import calendar
import datetime as dt
import math

SECONDS_PER_DAY = 86400.0
SECONDS_PER_WEEK = 604800.0
GPS_EPOCH_UNIX_S = 315964800.0
"""1980-01-06 00:00:00 UTC as unix seconds: the start of GPS week 0."""

# (first UTC day the value applies, GPS-UTC in seconds). From IERS Bulletin C;
# GPS-UTC = TAI-UTC - 19 s. No leap second has been announced after 2017-01-01.
LEAP_SECONDS_TABLE: tuple[tuple[dt.date, int], ...] = (
    (dt.date(1980, 1, 6), 0),
    (dt.date(1981, 7, 1), 1),
    (dt.date(1982, 7, 1), 2),
    (dt.date(1983, 7, 1), 3),
    (dt.date(1985, 7, 1), 4),
    (dt.date(1988, 1, 1), 5),
    (dt.date(1990, 1, 1), 6),
    (dt.date(1991, 1, 1), 7),
    (dt.date(1992, 7, 1), 8),
    (dt.date(1993, 7, 1), 9),
    (dt.date(1994, 7, 1), 10),
    (dt.date(1996, 1, 1), 11),
    (dt.date(1997, 7, 1), 12),
    (dt.date(1999, 1, 1), 13),
    (dt.date(2006, 1, 1), 14),
    (dt.date(2009, 1, 1), 15),
    (dt.date(2012, 7, 1), 16),
    (dt.date(2015, 7, 1), 17),
    (dt.date(2017, 1, 1), 18),
)

_UTC_STARTS_S = [calendar.timegm(d.timetuple()) for d, _ in LEAP_SECONDS_TABLE]
_LEAPS = [n for _, n in LEAP_SECONDS_TABLE]
# The same switch instants on the GPS-time scale (GPS runs ahead by the new value).
_GPS_STARTS_S = [u + n for u, n in zip(_UTC_STARTS_S, _LEAPS)]


def leap_seconds_at_utc(t_utc_s: float) -> int:
    """GPS-UTC [s] in force at UTC unix time ``t_utc_s`` (0 before 1981-07-01)."""
    i = bisect.bisect_right(_UTC_STARTS_S, t_utc_s) - 1
    return _LEAPS[max(i, 0)]


def leap_seconds_at_gps(t_gps_s: float) -> int:
    """GPS-UTC [s] in force at ``t_gps_s`` (GPS time expressed as "unix-like" seconds)."""
    i = bisect.bisect_right(_GPS_STARTS_S, t_gps_s) - 1
    return _LEAPS[max(i, 0)]


def gps_week_tow_to_gps_s(week: int, tow_s: float) -> float:
    """GPS week + seconds of week -> GPS time on the unix-like scale [s] (no leap removal)."""
    return GPS_EPOCH_UNIX_S + week * SECONDS_PER_WEEK + tow_s


def gps_to_utc_s(t_gps_s: float, leap_seconds: int | None = None) -> float:
    """GPS time [s, unix-like scale] -> UTC unix seconds.

    ``leap_seconds`` overrides the table (e.g. for data after a future leap second).
    """
    leap = leap_seconds_at_gps(t_gps_s) if leap_seconds is None else leap_seconds
    return t_gps_s - leap


def utc_to_gps_s(t_utc_s: float, leap_seconds: int | None = None) -> float:
    """UTC unix seconds -> GPS time on the unix-like scale [s]."""
    leap = leap_seconds_at_utc(t_utc_s) if leap_seconds is None else leap_seconds
    return t_utc_s + leap


def gps_week_tow_to_utc_s(week: int, tow_s: float, leap_seconds: int | None = None) -> float:
    """GPS week + seconds of week -> UTC unix seconds."""
    return gps_to_utc_s(gps_week_tow_to_gps_s(week, tow_s), leap_seconds)


def gps_week_of(t_gps_s: float) -> int:
    """The GPS week that contains GPS time ``t_gps_s`` (unix-like scale)."""
    return int((t_gps_s - GPS_EPOCH_UNIX_S) // SECONDS_PER_WEEK)


def day_start_s(date: dt.date) -> float:
    """UTC unix seconds of 00:00:00 on ``date``."""
    return float(calendar.timegm(date.timetuple()))


def utc_from_calendar(
    year: int, month: int, day: int, hour: int, minute: int, second: float
) -> float:
    """UTC calendar fields -> unix seconds (``second`` may carry a fraction).

    Raises ``ValueError`` for an impossible date (the caller counts it)."""
    whole = math.floor(second)
    base = calendar.timegm(dt.datetime(year, month, day, hour, minute, 0).timetuple())
    return base + whole + (second - whole)


def parse_nmea_time_of_day(text: str) -> float:
    """NMEA ``hhmmss[.sss]`` -> seconds of day; ``ValueError`` if malformed or out of range."""
    if len(text) < 6 or not text[:6].isdigit():
        raise ValueError(f"bad NMEA time {text!r}")
    hh, mm = int(text[0:2]), int(text[2:4])
    ss = float(text[4:])
    # 60.x is allowed: a leap second is written as 23:59:60.
    if hh > 23 or mm > 59 or not (0.0 <= ss < 61.0):
        raise ValueError(f"NMEA time out of range {text!r}")
    return hh * 3600.0 + mm * 60.0 + ss


def parse_nmea_date(text: str) -> dt.date:
    """NMEA RMC ``ddmmyy`` -> date (two-digit years: 80-99 -> 19xx, else 20xx, as GPS started 1980)."""
    if len(text) != 6 or not text.isdigit():
        raise ValueError(f"bad NMEA date {text!r}")
    d, m, y = int(text[0:2]), int(text[2:4]), int(text[4:6])
    year = 1900 + y if y >= 80 else 2000 + y
    return dt.date(year, m, d)


def nearest_day_time(tod_s: float, t_ref_s: float) -> float:
    """UTC unix time with time of day ``tod_s`` nearest to the reference time ``t_ref_s``.

    Used when the date is only known approximately (previous epoch, a host clock
    stamp): the day is the one that puts the fix within half a day of the reference,
    which is what makes midnight rollovers come out right in both directions.
    """
    day0 = math.floor(t_ref_s / SECONDS_PER_DAY) * SECONDS_PER_DAY
    best = day0 + tod_s
    for cand in (day0 - SECONDS_PER_DAY + tod_s, day0 + SECONDS_PER_DAY + tod_s):
        if abs(cand - t_ref_s) < abs(best - t_ref_s):
            best = cand
    return best

"""Time bases (GPS/UTC, leap seconds, NMEA dates) and the per-stream checker."""

from __future__ import annotations

import calendar
import datetime as dt

import numpy as np
import pytest

from rtkdr.io.readers.streamcheck import check_stream
from rtkdr.io.readers.timebase import (
    GPS_EPOCH_UNIX_S,
    gps_to_utc_s,
    gps_week_tow_to_utc_s,
    leap_seconds_at_gps,
    leap_seconds_at_utc,
    nearest_day_time,
    parse_nmea_date,
    parse_nmea_time_of_day,
    utc_to_gps_s,
)


def utc(*a) -> float:
    return float(calendar.timegm(dt.datetime(*a).timetuple()))


def test_gps_epoch() -> None:
    assert GPS_EPOCH_UNIX_S == utc(1980, 1, 6)


@pytest.mark.parametrize("when,leap", [
    ((1980, 1, 7), 0), ((1999, 6, 1), 13), ((2008, 12, 31, 23, 59, 59), 14), ((2009, 1, 1), 15),
    ((2016, 12, 31, 23, 59, 59), 17), ((2017, 1, 1), 18), ((2025, 7, 8), 18),
])
def test_leap_table(when, leap) -> None:
    assert leap_seconds_at_utc(utc(*when)) == leap


def test_leap_switch_on_gps_scale() -> None:
    # 2017-01-01 00:00:00 UTC is 00:00:18 GPST; one GPS second earlier, 17 s still applied
    t_gps = utc(2017, 1, 1) + 18
    assert leap_seconds_at_gps(t_gps) == 18 and leap_seconds_at_gps(t_gps - 1) == 17
    assert gps_to_utc_s(t_gps) == utc(2017, 1, 1)
    assert utc_to_gps_s(utc(2017, 1, 1)) == t_gps


def test_week_tow_leap() -> None:
    # 2025/07/08 19:34:18.499 GPST (RTKLIB drive) = GPS week 2374, tow 243258.499
    t = gps_week_tow_to_utc_s(2374, 2 * 86400 + 19 * 3600 + 34 * 60 + 18.499)
    assert t == pytest.approx(utc(2025, 7, 8, 19, 34, 18) + 0.499 - 18)
    assert gps_week_tow_to_utc_s(2374, 0.0, leap_seconds=19) == gps_week_tow_to_utc_s(2374, 0.0) - 1


def test_nmea_fields() -> None:
    assert parse_nmea_time_of_day("235959.50") == 86399.5
    assert parse_nmea_date("060321") == dt.date(2021, 3, 6)
    assert parse_nmea_date("010199") == dt.date(1999, 1, 1)
    for bad in ("2460", "246000", "12ab00"):
        with pytest.raises(ValueError):
            parse_nmea_time_of_day(bad)


def test_nearest_day_rollover() -> None:
    day = utc(2024, 3, 1)
    assert nearest_day_time(1.0, day - 2.0) == day + 1.0  # forward over midnight
    assert nearest_day_time(86399.0, day + 1.0) == day - 1.0  # backward over midnight
    assert nearest_day_time(43200.0 - 1, day) == day + 43199.0


def test_stream_checker_finds_injected_problems() -> None:
    t = list(1000.0 + np.arange(1000) * 0.01)  # 100 Hz, 10 s
    t[100] = t[99]  # duplicate stamp
    t[200], t[201] = t[201], t[200]  # swapped: one backward step
    t = t[:500] + [x + 2.0 for x in t[500:]]  # 2 s gap
    t = t[:800] + [x - 50.0 for x in t[800:]]  # clock jumps back 50 s
    t = t + [t[-1] + 1000.0]  # and forward 1000 s
    s = check_stream(t, "wheels")
    assert s.n == 1001
    assert s.rate_hz == pytest.approx(100.0)
    assert s.n_duplicates == 1
    assert s.n_out_of_order == 1
    assert s.n_jumps == 2
    assert len(s.gaps) == 1 and s.gaps[0].duration_s == pytest.approx(2.01)


def test_stream_checker_clean_and_empty() -> None:
    s = check_stream(np.arange(0, 60, 0.1))
    assert (s.n_gaps, s.n_out_of_order, s.n_duplicates, s.n_jumps) == (0, 0, 0, 0)
    assert s.duration_s == pytest.approx(59.9) and s.rate_hz == pytest.approx(10.0)
    assert check_stream([]).n == 0

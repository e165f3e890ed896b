"""UBX reader: the real mixed capture, and NAV / ESF-MEAS messages generated with pyubx2."""

from __future__ import annotations

import calendar
import io
import math
import struct
from pathlib import Path

import pytest
from pyubx2 import GET, UBXMessage, UBXReader

from rtkdr.core.types import Fix, GnssFix, Imu, WheelSpeed, WheelTicks
from rtkdr.io.errors import ReadReport
from rtkdr.io.readers import ReaderContext, open_reader
from rtkdr.io.readers.timebase import GPS_EPOCH_UNIX_S, SECONDS_PER_WEEK
from rtkdr.io.readers.ubx import sign_extend_24

FIX = Path(__file__).parent / "fixtures" / "nmea"


def read(data: bytes, **ctx):
    rep = ReadReport("mem.ubx")
    return list(open_reader(io.BytesIO(data), kind="ubx", report=rep, context=ReaderContext(**ctx))), rep


def pvt(itow=1000, carr=2, fix_type=3, fix_ok=1, diff=0, valid=1, nano=-5000, **kw) -> bytes:
    return UBXMessage("NAV", "NAV-PVT", GET, iTOW=itow, year=2024, month=1, day=2, hour=3, min=4, second=5,
                      validDate=valid, validTime=valid, nano=nano, fixType=fix_type, gnssFixOk=fix_ok,
                      diffSoln=diff, carrSoln=carr, numSV=20, lon=13.4, lat=52.5, height=100000, hAcc=14,
                      velN=3000, velE=-4000, **kw).serialize()


def esf(words: list[tuple[int, int]], time_tag=5000) -> bytes:
    payload = struct.pack("<IHH", time_tag, len(words) << 11, 0)
    for value, dtype in words:
        payload += struct.pack("<I", (value & 0xFFFFFF) | (dtype << 24))
    return UBXMessage(b"\x10", b"\x02", GET, payload=payload).serialize()


def test_real_capture_every_byte_accounted() -> None:
    rep = ReadReport("nofix")
    recs = list(open_reader(FIX / "ublox_nofix_mixed.ubx", report=rep))
    assert recs == []  # the capture has CFG/ACK frames and NMEA, no NAV solution
    assert rep.records["ubx frames"] == 160
    # all 818 valid NMEA sentences of the README are counted (not silently skipped)
    assert rep.rejected["NMEA sentence in UBX stream (read with kind='nmea')"] == 818
    assert rep.rejected["non-UBX bytes"] == 0


def test_real_mixed_log_nav_pvt() -> None:
    rep = ReadReport("mixed")
    recs = list(open_reader(FIX / "ublox_mixed_ubx_nmea.log", kind="ubx", report=rep))
    assert len(recs) == 2 and all(r.fix == Fix.SINGLE for r in recs)
    assert recs[0].lat_deg == pytest.approx(53.4505929) and recs[0].h_std_m == pytest.approx(42.23)
    assert recs[1].t_s - recs[0].t_s == pytest.approx(1.0, abs=1e-3)


def test_nav_pvt_rtk_fixed() -> None:
    (r,), rep = read(pvt())
    assert r.fix == Fix.RTK_FIXED
    t = calendar.timegm((2024, 1, 2, 3, 4, 5)) - 5000e-9
    assert r.t_s == pytest.approx(t, abs=1e-9)
    assert (r.lat_deg, r.lon_deg) == (52.5, 13.4)
    assert r.height_m == pytest.approx(100.0) and r.h_std_m == pytest.approx(0.014)
    assert r.speed_mps == pytest.approx(5.0)
    assert r.course_rad == pytest.approx(math.atan2(-4, 3) % (2 * math.pi))


@pytest.mark.parametrize("carr,fix_type,diff,fix_ok,expected", [
    (2, 3, 0, 1, Fix.RTK_FIXED), (1, 3, 1, 1, Fix.RTK_FLOAT), (0, 3, 1, 1, Fix.DGNSS),
    (0, 3, 0, 1, Fix.SINGLE), (0, 2, 0, 1, Fix.SINGLE), (0, 1, 0, 1, Fix.DEAD_RECKONING),
])
def test_fix_mapping(carr, fix_type, diff, fix_ok, expected) -> None:
    (r,), _ = read(pvt(carr=carr, fix_type=fix_type, diff=diff, fix_ok=fix_ok))
    assert r.fix == expected


def test_no_fix_counted() -> None:
    recs, rep = read(pvt(carr=0, fix_type=0, fix_ok=0))
    assert recs == [] and rep.rejected["no fix"] == 1


def test_week_itow_leap_from_timegps_and_hppos() -> None:
    """Without a valid PVT date, time is iTOW + week (NAV-TIMEGPS) - leapS."""
    itow = 243258500
    tg = UBXMessage("NAV", "NAV-TIMEGPS", GET, iTOW=itow, week=2373, leapS=18, towValid=1, weekValid=1,
                    leapSValid=1).serialize()
    hp = UBXMessage("NAV", "NAV-HPPOSLLH", GET, iTOW=itow, lat=52.5, lon=13.4, height=100000, hAcc=140).serialize()
    st = UBXMessage("NAV", "NAV-STATUS", GET, iTOW=itow, gpsFix=3, gpsFixOk=1, carrSoln=1).serialize()
    (r,), rep = read(tg + st + hp)
    assert r.t_s == pytest.approx(GPS_EPOCH_UNIX_S + 2373 * SECONDS_PER_WEEK + itow / 1000 - 18)
    assert r.fix == Fix.RTK_FLOAT and r.h_std_m == pytest.approx(0.140)  # pyubx2 hAcc is in mm
    # the context's leap seconds win over the receiver's
    (r2,), _ = read(tg + st + hp, leap_seconds=17)
    assert r2.t_s - r.t_s == pytest.approx(1.0)


def test_no_week_is_counted() -> None:
    hp = UBXMessage("NAV", "NAV-HPPOSLLH", GET, iTOW=1000, lat=52.5, lon=13.4, height=1000, hAcc=140).serialize()
    recs, rep = read(hp)
    assert recs == [] and sum(v for k, v in rep.rejected.items() if k.startswith("no GPS week")) == 1


def test_sign_extend() -> None:
    assert sign_extend_24(0xFFFFFF) == -1
    assert sign_extend_24(0x800000) == -(1 << 23)
    assert sign_extend_24(0x7FFFFF) == (1 << 23) - 1


def test_esf_meas_negative_values_round_trip() -> None:
    gyro_z_lsb, acc_x_lsb, acc_z_lsb, speed_lsb = -4096 * 10, -1024 * 2, -10042, -1500
    frame = esf([(gyro_z_lsb, 5), (acc_x_lsb, 16), (acc_z_lsb, 18), (speed_lsb, 11)])
    # pyubx2 sees the same frame (checksum, length) as we do
    parsed = UBXReader.parse(frame)
    assert parsed.identity == "ESF-MEAS" and parsed.numMeas == 4
    recs, rep = read(pvt(itow=1000) + frame)
    gnss = [r for r in recs if isinstance(r, GnssFix)]
    imu = [r for r in recs if isinstance(r, Imu)]
    ws = [r for r in recs if isinstance(r, WheelSpeed)]
    assert len(gnss) == 1 and len(imu) == 1 and len(ws) == 1
    i = imu[0]
    # FRD -> FLU: z rates and forces change sign
    assert i.gyro_z_rps == pytest.approx(math.radians(10.0))
    assert i.acc_x_mps2 == pytest.approx(-2.0)
    assert i.acc_z_mps2 == pytest.approx(10042 / 1024)
    assert math.isnan(i.gyro_x_rps)
    assert ws[0].speed_mps == pytest.approx(-1.5) and ws[0].reverse
    assert i.t_s == pytest.approx(gnss[0].t_s)  # time anchored at the first NAV epoch


def test_esf_wheel_ticks_direction() -> None:
    back = 1 << 23
    frame = esf([(100, 6), (101, 7), (102 | back, 8), (103 | back, 9)])
    recs, rep = read(pvt() + frame + esf([(200, 6)], time_tag=5100))
    ticks = [r for r in recs if isinstance(r, WheelTicks)]
    assert ticks == [WheelTicks(ticks[0].t_s, 100.0, 101.0, 102.0, 103.0, True)]
    assert rep.rejected["ESF-MEAS with fewer than four wheel-tick fields"] == 1


def test_corrupt_frames_counted() -> None:
    good = pvt()
    bad = bytearray(pvt(itow=2000))
    bad[20] ^= 0xFF
    recs, rep = read(b"junk!" + good + bytes(bad) + good[:30])
    assert len(recs) == 1
    assert rep.rejected["bad UBX checksum (or a false sync in junk)"] >= 1
    assert rep.rejected["truncated UBX frame at end of file"] == 1
    assert rep.rejected["non-UBX bytes"] >= 1

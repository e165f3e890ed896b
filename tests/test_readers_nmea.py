"""NMEA reader on the real fixtures (counts from tests/fixtures/nmea/README.md) and time handling."""

from __future__ import annotations

import datetime as dt
import io
import math
import re
from collections import Counter
from pathlib import Path

import pytest

from rtkdr.core.types import Fix, GnssFix
from rtkdr.io.errors import ReadReport
from rtkdr.io.readers import ReaderContext, open_reader

FIX = Path(__file__).parent / "fixtures" / "nmea"
README = (FIX / "README.md").read_text()


def _readme_table() -> dict[str, dict[str, int]]:
    rows = {}
    for line in README.splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            name = cells[0].strip("`")
            rows[name] = {"gga": int(cells[5]), "gga_fix": int(cells[6]), "bad": int(cells[7]), "junk": int(cells[8])}
    return rows


def _readme_valid() -> dict[str, Counter]:
    out = {}
    for line in README.splitlines():
        m = re.match(r"- `([^`]+)`: (.*)", line)
        if m:
            out[m.group(1)] = Counter({k: int(v) for k, v in (p.rsplit(" ", 1) for p in m.group(2).split(", "))})
    return out


TABLE = _readme_table()
VALID = _readme_valid()
# Files without an RMC date need the date from the context (the README gives it).
DATES = {"gnss_lib_py_wrong_checksum.nmea": dt.date(2020, 5, 14), "ublox_mixed_ubx_nmea.log": dt.date(2021, 3, 7)}


def read(name: str, **ctx) -> tuple[list[GnssFix], ReadReport]:
    rep = ReadReport(name)
    context = ReaderContext(date=DATES.get(name), **ctx)
    return list(open_reader(FIX / name, kind="nmea", report=rep, context=context)), rep


def test_readme_parsed() -> None:
    assert len(TABLE) == 11 and len(VALID) == 11


@pytest.mark.parametrize("name", sorted(TABLE))
def test_sentence_counts_match_readme(name: str) -> None:
    recs, rep = read(name)
    valid = Counter({k[5:]: v for k, v in rep.records.items() if k.startswith("nmea ")})
    assert valid == VALID[name]
    assert rep.rejected["bad checksum"] == TABLE[name]["bad"]
    assert rep.rejected["non-NMEA line"] == TABLE[name]["junk"]


@pytest.mark.parametrize("name", sorted(TABLE))
def test_no_sentence_lost(name: str) -> None:
    """Every `$ADDR,...*` in the file is either a valid sentence or a counted bad checksum."""
    data = (FIX / name).read_bytes()
    n_all = len(re.findall(rb"\$[A-Z][A-Z0-9]{1,9},[\x20-\x23\x25-\x29\x2b-\x7e]*\*", data))
    recs, rep = read(name)
    n_valid = sum(v for k, v in rep.records.items() if k.startswith("nmea "))
    assert n_valid + rep.rejected["bad checksum"] == n_all


# GnssFix per file: one per GGA epoch with a fix, plus epochs that have only a valid RMC.
EXPECTED_FIXES = {
    "bad_checksum_rmc.nmea": 1, "bad_checksum_ublox.nmea": 1, "gnss_lib_py_wrong_checksum.nmea": 2,
    "pixel6_gnsslogger.txt": 48, "ublox7_gp_nmea.nmea": 2, "ublox_f9p_gn_full_epoch.nmea": 1,
    "ublox_f9p_mixed2.log": 1, "ublox_mixed_ubx_nmea.log": 2, "ublox_nofix_mixed.ubx": 0,
    "ublox_startup_nofix.nmea": 0, "unicore_um981_gn.nmea": 2,
}
# GNGGA and INGGA of the same second in the composite epoch are one epoch.
SAME_EPOCH_GGA = {"ublox_f9p_gn_full_epoch.nmea": 1}


@pytest.mark.parametrize("name", sorted(TABLE))
def test_gga_fixes_become_gnss_records(name: str) -> None:
    recs, rep = read(name)
    assert len(recs) == EXPECTED_FIXES[name]
    from_gga = [r for r in recs if math.isfinite(r.height_m)]  # RMC-only epochs have no height
    assert len(from_gga) == TABLE[name]["gga_fix"] - SAME_EPOCH_GGA.get(name, 0)
    for r in recs:
        assert abs(r.lat_deg) <= 90 and abs(r.lon_deg) <= 180 and r.fix in (1, 2, 4, 5)
        assert 1.5e9 < r.t_s < 1.9e9
    assert rep.records["gnss"] == len(recs)


def test_expected_fix_counts() -> None:
    assert len(read("pixel6_gnsslogger.txt")[0]) == 48
    assert len(read("gnss_lib_py_wrong_checksum.nmea")[0]) == 2
    assert len(read("unicore_um981_gn.nmea")[0]) == 2
    assert len(read("ublox_mixed_ubx_nmea.log")[0]) == 2
    assert len(read("ublox_nofix_mixed.ubx")[0]) == 0
    assert read("ublox_nofix_mixed.ubx")[1].rejected["no fix"] == 90  # one per epoch (RMC V / GGA quality 0)


def test_full_epoch_fields() -> None:
    (r,), rep = read("ublox_f9p_gn_full_epoch.nmea")
    assert r.t_s == pytest.approx(dt.datetime(2021, 3, 6, 10, 36, 7, tzinfo=dt.timezone.utc).timestamp())
    assert r.lat_deg == pytest.approx(53 + 27.03942 / 60, abs=1e-9)
    assert r.lon_deg == pytest.approx(-(2 + 14.42462 / 60), abs=1e-9)  # GNS/GGA, not the edited RMC longitude
    assert r.height_m == pytest.approx(56.0 + 48.5)  # ellipsoidal = altitude + geoid separation
    assert r.h_std_m == pytest.approx(math.hypot(15.0, 24.0))
    assert (r.std_north_m, r.std_east_m) == (15.0, 24.0)
    assert r.num_sv == 6 and r.hdop == pytest.approx(5.88)
    assert r.speed_mps == pytest.approx(0.046 * 1852 / 3600)


def test_android_lines_and_rmc_speed() -> None:
    recs, rep = read("pixel6_gnsslogger.txt")
    t0 = dt.datetime(2023, 11, 7, 23, 42, 57, tzinfo=dt.timezone.utc).timestamp()
    assert recs[0].t_s == pytest.approx(t0)
    assert recs[0].height_m == pytest.approx(51.9 - 28.4)
    assert all(b.t_s > a.t_s for a, b in zip(recs, recs[1:]))


def test_no_date_is_counted_not_dropped() -> None:
    rep = ReadReport("x")
    recs = list(open_reader(FIX / "gnss_lib_py_wrong_checksum.nmea", kind="nmea", report=rep))
    assert recs == []
    assert rep.rejected["no date (no RMC/ZDA and no ReaderContext.date)"] == 2


def _gga(hhmmss: str, lat: str = "4807.038", q: int = 4) -> str:
    body = f"GPGGA,{hhmmss},{lat},N,01131.000,E,{q},08,0.9,545.4,M,46.9,M,,"
    ck = 0
    for ch in body.encode():
        ck ^= ch
    return f"${body}*{ck:02X}\r\n"


def _rmc(hhmmss: str, ddmmyy: str) -> str:
    body = f"GPRMC,{hhmmss},A,4807.038,N,01131.000,E,022.4,084.4,{ddmmyy},003.1,W"
    ck = 0
    for ch in body.encode():
        ck ^= ch
    return f"${body}*{ck:02X}\r\n"


def _read_text(text: str, **ctx) -> tuple[list[GnssFix], ReadReport]:
    rep = ReadReport("mem")
    return list(open_reader(io.BytesIO(text.encode()), kind="nmea", report=rep, context=ReaderContext(**ctx))), rep


def test_midnight_rollover_with_context_date() -> None:
    recs, rep = _read_text(_gga("235959.50") + _gga("000000.50") + _gga("000001.50"), date=dt.date(2024, 2, 28))
    day = dt.datetime(2024, 2, 28, tzinfo=dt.timezone.utc).timestamp()
    assert [r.t_s - day for r in recs] == pytest.approx([86399.5, 86400.5, 86401.5])
    assert recs[0].fix == Fix.RTK_FIXED


def test_midnight_rollover_before_first_rmc() -> None:
    """Epochs before the first RMC are dated backwards from it, across midnight."""
    text = _gga("235959.00") + _gga("000000.00") + _rmc("000000.00", "010324") + _gga("000001.00")
    recs, rep = _read_text(text)
    day = dt.datetime(2024, 3, 1, tzinfo=dt.timezone.utc).timestamp()
    assert [r.t_s - day for r in recs] == pytest.approx([-1.0, 0.0, 1.0])
    assert recs[1].speed_mps == pytest.approx(22.4 * 1852 / 3600)
    assert recs[1].course_rad == pytest.approx(math.radians(84.4))


def test_rmc_date_wins_over_context() -> None:
    recs, _ = _read_text(_rmc("120000.00", "150624") + _gga("120000.00"), date=dt.date(2000, 1, 1))
    assert recs[0].t_s == pytest.approx(dt.datetime(2024, 6, 15, 12, tzinfo=dt.timezone.utc).timestamp())


def test_absurd_values_rejected() -> None:
    recs, rep = _read_text(_gga("120000.00", lat="20000.000") + _gga("120001.00"), date=dt.date(2024, 1, 1))
    assert len(recs) == 1
    assert rep.rejected["GGA position out of range"] == 1

"""RTKLIB .pos reader: the real drive_0708 solution against its gnss.csv, and hand-written files."""

from __future__ import annotations

import csv
import io
import math
from collections import Counter
from pathlib import Path

import pytest

from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.readers import ReaderContext, open_reader
from rtkdr.io.readers.timebase import GPS_EPOCH_UNIX_S, SECONDS_PER_WEEK

DRIVE = Path(__file__).parent / "data" / "rtklib-drive-0708"
POS = DRIVE / "raw" / "gnss_1934_sf.pos"


def _csv(path: Path) -> list[dict[str, str]]:
    with open(path) as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


@pytest.fixture(scope="module")
def pos():
    rep = ReadReport("pos")
    return list(open_reader(POS, report=rep)), rep


def test_real_pos_epochs_and_fix_counts(pos) -> None:
    recs, rep = pos
    assert len(recs) == 2197 and rep.n_rejected == 0
    assert Counter(r.fix for r in recs) == {4: 2189, 5: 8}


def test_real_pos_equals_gnss_csv(pos) -> None:
    recs, _ = pos
    rows = _csv(DRIVE / "gnss.csv")
    assert len(rows) == len(recs)
    for r, row in zip(recs, rows):
        assert r.t_s == pytest.approx(float(row["t_s"]), abs=1e-6)  # GPST - 18 s
        assert r.lat_deg == pytest.approx(float(row["lat_deg"]), abs=1e-7)
        assert r.lon_deg == pytest.approx(float(row["lon_deg"]), abs=1e-7)
        assert r.height_m == pytest.approx(float(row["height_m"]), abs=1e-4)
        assert r.h_std_m == pytest.approx(float(row["h_std_m"]), abs=1e-4)
        assert r.num_sv == float(row["num_sv"])
        assert r.speed_mps == pytest.approx(float(row["speed_mps"]), abs=1e-3)
        if row["course_deg"]:
            assert math.degrees(r.course_rad) == pytest.approx(float(row["course_deg"]), abs=0.05)
        else:
            assert math.isnan(r.course_rad)


def test_real_pos_time_is_gpst_minus_18(pos) -> None:
    recs, _ = pos
    # first line: 2025/07/08 19:34:18.499 GPST
    import calendar

    gpst = calendar.timegm((2025, 7, 8, 19, 34, 18)) + 0.499
    assert recs[0].t_s == pytest.approx(gpst - 18.0, abs=1e-6)


WEEK_POS = """\
% program   : RTKPOST ver.demo5
% (lat/lon/height=WGS84/ellipsoidal,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites)
%  GPST                  latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio
2373 243258.500   40.096626800 -105.147448300  1601.4740   1  21   0.0300   0.0400   0.0100   0.0000   0.0000   0.0000   0.00    0.0
2373 243258.750   40.096626900 -105.147448400  1601.4750   2  21   0.0300   0.0400   0.0100   0.0000   0.0000   0.0000   0.00    0.0
2373 243259.000   40.096627000 -105.147448500  1601.4760   5  21   0.3000   0.4000   0.0100   0.0000   0.0000   0.0000   0.00    0.0
2373 243259.250   40.096627000 -105.147448500  1601.4760   3  21   0.3000   0.4000   0.0100   0.0000   0.0000   0.0000   0.00    0.0
2373 243259.500   40.096627000 -105.147448500  1601.4760   6  21   0.3000   0.4000   0.0100   0.0000   0.0000   0.0000   0.00    0.0
2373 243259.750   40.096627000 -105.147448500  1601.4760   4  21   0.3000   0.4000   0.0100   0.0000   0.0000   0.0000   0.00    0.0
"""


def test_week_format_pos() -> None:
    rep = ReadReport("week.pos")
    recs = list(open_reader(io.BytesIO(WEEK_POS.encode()), kind="pos", report=rep))
    assert [r.fix for r in recs] == [4, 5, 1, 2, 1, 2]
    t_gps = GPS_EPOCH_UNIX_S + 2373 * SECONDS_PER_WEEK + 243258.5
    assert recs[0].t_s == pytest.approx(t_gps - 18.0)
    assert recs[0].h_std_m == pytest.approx(0.05)
    assert (recs[0].std_north_m, recs[0].std_east_m) == (0.03, 0.04)
    assert math.isnan(recs[0].speed_mps)  # no velocity columns


def test_utc_header_and_context_conflict() -> None:
    text = WEEK_POS.replace("%  GPST ", "%  UTC  ")
    recs = list(open_reader(io.BytesIO(text.encode()), kind="pos", report=ReadReport("u")))
    assert recs[0].t_s == pytest.approx(GPS_EPOCH_UNIX_S + 2373 * SECONDS_PER_WEEK + 243258.5)
    with pytest.raises(DriveFormatError, match="line 4"):
        list(open_reader(io.BytesIO(text.encode()), kind="pos", report=ReadReport("u"),
                         context=ReaderContext(pos_time_system="GPST")))


def test_ecef_variant() -> None:
    from rtkdr.io.readers.rtklib import WGS84_A_M

    lat, lon = 40.0, -105.0
    x = WGS84_A_M / math.sqrt(1 - 0.00669437999014 * math.sin(math.radians(lat)) ** 2)
    n = x
    X = n * math.cos(math.radians(lat)) * math.cos(math.radians(lon))
    Y = n * math.cos(math.radians(lat)) * math.sin(math.radians(lon))
    Z = n * (1 - 0.00669437999014) * math.sin(math.radians(lat))
    text = (
        "%  GPST                  x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns   sdx(m)   sdy(m)   sdz(m)  sdxy(m)  sdyz(m)  sdzx(m) age(s)  ratio\n"
        f"2025/07/08 19:34:18.499 {X:.4f} {Y:.4f} {Z:.4f} 1 20 0.0100 0.0100 0.0100 0.0000 0.0000 0.0000 0.00 0.0\n"
    )
    (r,) = list(open_reader(io.BytesIO(text.encode()), kind="pos", report=ReadReport("x")))
    assert r.lat_deg == pytest.approx(lat, abs=1e-8) and r.lon_deg == pytest.approx(lon, abs=1e-8)
    assert r.height_m == pytest.approx(0.0, abs=1e-3)
    assert r.h_std_m == pytest.approx(math.hypot(0.01, 0.01), abs=1e-6)  # isotropic: any rotation keeps it


def test_bad_lines_counted() -> None:
    lines = WEEK_POS.splitlines(keepends=True)
    text = "".join(lines[:3]) + lines[3].replace("40.096626800", "nan") + lines[4][:30] + "\n" + lines[5].replace(" 5 ", " 0 ") + "garbage here\n" + lines[6]
    rep = ReadReport("bad")
    recs = list(open_reader(io.BytesIO(text.encode()), kind="pos", report=rep))
    assert len(recs) == 1
    assert rep.rejected["non-finite value"] == 1
    assert rep.rejected["wrong number of fields"] == 2
    assert rep.rejected["no solution (Q=0)"] == 1


def test_pos_time_system_in_drive_toml_is_case_blind(tmp_path):
    from rtkdr.io.errors import DriveFormatError

    ctx = ReaderContext.from_drive_toml({"gnss": {"pos_time_system": "gpst"}}, tmp_path)
    assert ctx.pos_time_system == "GPST"
    with pytest.raises(DriveFormatError, match=r"must be one of \('GPST', 'UTC'\), not 'tai'"):
        ReaderContext.from_drive_toml({"gnss": {"pos_time_system": "tai"}}, tmp_path)

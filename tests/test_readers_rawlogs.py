"""Registry (suffix, then content sniffing) and load_raw_streams over drive folders."""

from __future__ import annotations

import io
import shutil
import tomllib
from pathlib import Path

import pytest

from rtkdr.core.types import GnssFix, WheelSpeeds, YawRate
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.rawlogs import load_raw_streams
from rtkdr.io.readers import open_reader, sniff_kind

HERE = Path(__file__).parent
FIX = HERE / "fixtures" / "nmea"
COMMA = HERE / "data" / "comma2k19-rav4-highway"
RTKLIB = HERE / "data" / "rtklib-drive-0708"


@pytest.mark.parametrize("path,kind", [
    (FIX / "pixel6_gnsslogger.txt", "nmea"),
    (FIX / "ublox_f9p_mixed2.log", "ubx"),  # has NAV-PVT: the richer stream wins
    (FIX / "ublox7_gp_nmea.nmea", "nmea"),
    (COMMA / "can.log", "candump"),
    (RTKLIB / "raw" / "gnss_1934_sf.pos", "pos"),
])
def test_sniffing(path: Path, kind: str) -> None:
    assert sniff_kind(path.read_bytes()[:65536]) == kind


def test_unknown_content_is_fatal_and_named() -> None:
    f = io.BytesIO(b"hello world\n" * 10)
    f.name = "notes.bin"
    with pytest.raises(DriveFormatError, match="notes.bin"):
        list(open_reader(f, report=ReadReport("x")))
    with pytest.raises(DriveFormatError, match="unknown reader kind"):
        open_reader(f, kind="gpx", report=ReadReport("x"))


def test_comma_folder(tmp_path: Path) -> None:
    rs = load_raw_streams(COMMA, tomllib.loads((COMMA / "drive.toml").read_text()))
    assert rs.sources == ["can.log"]
    assert len(rs.wheels) == 4974 and len(rs.yaw_rate) == 4974
    assert all(isinstance(w, WheelSpeeds) for w in rs.wheels)
    assert rs.stats["wheels"].n_gaps == 0 and rs.stats["wheels"].rate_hz > 80


def test_rtklib_folder_finds_raw_subfolder() -> None:
    rs = load_raw_streams(RTKLIB, tomllib.loads((RTKLIB / "drive.toml").read_text()))
    assert rs.sources == ["raw/gnss_1934_sf.pos"] and len(rs.gnss) == 2197


def test_sorting_and_duplicates_counted(tmp_path: Path) -> None:
    """Two overlapping NMEA logs: the duplicate epochs are removed and counted, the rest sorted."""
    lines = (FIX / "pixel6_gnsslogger.txt").read_bytes().splitlines(keepends=True)
    (tmp_path / "a.nmea").write_bytes(b"".join(lines[40:]))
    (tmp_path / "b.nmea").write_bytes(b"".join(lines[:50]))
    shutil.copy(FIX / "README.md", tmp_path / "README.md")  # not a log: ignored
    rs = load_raw_streams(tmp_path, {})
    assert rs.sources == ["a.nmea", "b.nmea"]
    assert len(rs.gnss) == 48
    assert rs.n_duplicates["gnss"] == 5  # lines 40..49 = 5 GGA+RMC epochs in both files
    assert rs.n_out_of_order["gnss"] == 25  # all of b.nmea (25 epochs) comes after a.nmea ends
    assert all(b.t_s > a.t_s for a, b in zip(rs.gnss, rs.gnss[1:]))
    summary = rs.reports[-1]
    assert summary.rejected["gnss: exact duplicate record (removed)"] == 5


def test_can_log_without_map_is_skipped_with_a_note(tmp_path: Path) -> None:
    with open(COMMA / "can.log", "rb") as f:
        (tmp_path / "can.log").write_bytes(b"".join(next(f) for _ in range(100)))
    rs = load_raw_streams(tmp_path, {})
    assert rs.empty and any("no [can] map" in n for r in rs.reports for n in r.notes)


def test_date_from_argument_for_nmea_without_rmc(tmp_path: Path) -> None:
    import datetime as dt

    shutil.copy(FIX / "gnss_lib_py_wrong_checksum.nmea", tmp_path / "g.nmea")
    assert load_raw_streams(tmp_path, {}).gnss == []
    rs = load_raw_streams(tmp_path, {}, date=dt.date(2020, 5, 14))
    assert len(rs.gnss) == 2 and isinstance(rs.gnss[0], GnssFix)
    rs2 = load_raw_streams(tmp_path, {"gnss": {"date": dt.date(2020, 5, 14)}})
    assert rs2.gnss == rs.gnss


def test_rosbag_reader_is_import_guarded(tmp_path: Path) -> None:
    pytest.importorskip  # noqa: B018 (documentation: this test is about the *missing* extra)
    try:
        import rosbags  # noqa: F401
    except ImportError:
        bag = tmp_path / "drive.bag"
        bag.write_bytes(b"#ROSBAG V2.0\n")
        with pytest.raises(DriveFormatError, match="pip install rosbags"):
            list(open_reader(bag, report=ReadReport("bag")))
    else:
        pytest.skip("rosbags is installed: the guard cannot be exercised")

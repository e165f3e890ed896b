"""Drive-folder reader: every bad-input case gives a located error or a counted skip."""

import math
import shutil
from pathlib import Path

import pytest

from rtkdr.core.types import WheelSpeed, WheelSpeeds, WheelTicks
from rtkdr.io.drive import load_drive
from rtkdr.io.errors import DriveFormatError
from rtkdr.io.projection import Plane


def write(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


GNSS_OK = "t_s,lat_deg,lon_deg,fix,h_std_m\n1.0,37.4,127.1,4,0.02\n1.1,37.40001,127.1,4,0.02\n"


def test_missing_required_column_names_file_line_column(tmp_path):
    write(tmp_path, "gnss.csv", "# comment\nt_s,lat_deg,height_m\n1.0,37.4,10\n")
    with pytest.raises(DriveFormatError) as exc:
        load_drive(tmp_path)
    msg = str(exc.value)
    assert "gnss.csv" in msg and "line 2" in msg and "'lon_deg'" in msg


def test_unparseable_number_names_line_and_column(tmp_path):
    write(tmp_path, "gnss.csv", "t_s,lat_deg,lon_deg\n1.0,37.4,127.1\n1.1,37.4x,127.1\n")
    with pytest.raises(DriveFormatError, match=r"gnss.csv, line 3, column 'lat_deg': not a number: '37.4x'"):
        load_drive(tmp_path)


def test_time_going_backwards_is_fatal(tmp_path):
    write(tmp_path, "yaw_rate.csv", "t_s,yaw_rate_dps\n1.0,0.1\n2.0,0.1\n1.5,0.1\n")
    with pytest.raises(DriveFormatError, match=r"yaw_rate.csv, line 4, column 't_s': time goes backwards"):
        load_drive(tmp_path)


def test_nan_and_duplicates_are_skipped_and_counted(tmp_path):
    write(tmp_path, "gnss.csv", GNSS_OK)
    write(tmp_path, "wheels.csv", "t_s,speed_mps\n1.0,5.0\n1.0,5.0\n1.01,nan\n1.02,\n1.03,5.1\n1.03,5.2\n1.04,5.3\n")
    d = load_drive(tmp_path)
    assert [w.t_s for w in d.wheels] == [1.0, 1.03, 1.04]
    rep = next(r for r in d.reports if r.source == "wheels.csv")
    assert rep.rejected["wheels.csv: duplicate row"] == 1
    assert rep.rejected["wheels.csv: nan/inf required field 'speed_mps'"] == 1
    assert rep.rejected["wheels.csv: empty required field 'speed_mps'"] == 1
    assert rep.rejected["wheels.csv: repeated time stamp"] == 1
    assert rep.records["wheels"] == 3
    assert "line 3" in rep.examples["wheels.csv: duplicate row"][0]
    assert "skipped" in rep.summary()


def test_optional_fields_may_be_empty(tmp_path):
    write(tmp_path, "gnss.csv", "t_s,lat_deg,lon_deg,height_m,fix,h_std_m\n1.0,37.4,127.1,,,\n")
    d = load_drive(tmp_path)
    g = d.gnss[0]
    assert math.isnan(g.height_m) and math.isnan(g.h_std_m) and g.fix == 1


def test_lat_out_of_range_is_counted(tmp_path):
    write(tmp_path, "gnss.csv", "t_s,lat_deg,lon_deg\n1.0,97.4,127.1\n2.0,37.4,127.1\n")
    d = load_drive(tmp_path)
    assert len(d.gnss) == 1
    rep = d.reports[0]
    assert rep.rejected["gnss.csv: latitude/longitude out of range"] == 1 and rep.records["gnss"] == 1


@pytest.mark.parametrize(
    "header,row,cls",
    [
        ("t_s,speed_mps,reverse", "1.0,3.0,1", WheelSpeed),
        ("t_s,fl_mps,fr_mps,rl_mps,rr_mps", "1.0,1,2,3,4", WheelSpeeds),
        ("t_s,fl_ticks,fr_ticks,rl_ticks,rr_ticks", "1.0,10,20,30,40", WheelTicks),
    ],
)
def test_three_wheel_forms(tmp_path, header, row, cls):
    write(tmp_path, "wheels.csv", f"{header}\n{row}\n")
    d = load_drive(tmp_path)
    assert type(d.wheels[0]) is cls
    if cls is WheelSpeed:
        assert d.wheels[0].reverse is True


def test_wheels_without_known_columns(tmp_path):
    write(tmp_path, "wheels.csv", "# CAN export\nt_s,v\n1.0,3\n")
    with pytest.raises(DriveFormatError, match=r"wheels.csv, line 2: no wheel columns.*\(header: t_s, v\)"):
        load_drive(tmp_path)
    (tmp_path / "wheels.csv").unlink()
    write(tmp_path, "imu.csv", "# phone\nt_s,ax\n1.0,3\n")
    with pytest.raises(DriveFormatError, match=r"imu.csv, line 2: no IMU columns.*header: t_s, ax"):
        load_drive(tmp_path)


def test_units_converted_to_si(tmp_path):
    write(tmp_path, "yaw_rate.csv", "t_s,yaw_rate_dps\n1.0,90\n")
    write(tmp_path, "imu.csv", "t_s,acc_x_mps2,gyro_y_dps\n1.0,0.5,-180\n")
    d = load_drive(tmp_path)
    assert d.yaw_rate[0].yaw_rate_rps == pytest.approx(math.pi / 2)
    assert d.imu[0].gyro_y_rps == pytest.approx(-math.pi)
    assert math.isnan(d.imu[0].acc_z_mps2)


def test_not_a_folder():
    with pytest.raises(DriveFormatError, match="not a drive folder"):
        load_drive("/nonexistent/drive")


def test_bad_drive_toml(tmp_path):
    write(tmp_path, "drive.toml", "name = \n")
    with pytest.raises(DriveFormatError, match="drive.toml: not valid TOML"):
        load_drive(tmp_path)


def test_segments_need_label(tmp_path):
    write(tmp_path, "segments.csv", "t_start_s,t_end_s\n1,2\n")
    with pytest.raises(DriveFormatError, match="'label'"):
        load_drive(tmp_path)


def test_real_drive_reads_completely(comma_drive):
    d = comma_drive
    assert (len(d.gnss), len(d.wheels), len(d.yaw_rate), len(d.imu), len(d.reference.t_s)) == (579, 4974, 4974, 6256, 1200)
    assert all(r.n_rejected == 0 for r in d.reports)
    assert d.segments[0].label == "highway"


def test_projection_round_trip_and_korean_tm():
    lat, lon = [37.40, 37.41], [127.10, 127.11]
    for spec in ("tm", "utm", "EPSG:5186"):
        plane = Plane.for_drive(spec, lat, lon)
        e, n = plane.to_grid(lat, lon)
        lat2, lon2 = plane.to_geodetic(e, n)
        assert lat2 == pytest.approx(lat, abs=1e-9) and lon2 == pytest.approx(lon, abs=1e-9)
    # EPSG:5186 (Korea 2000 / central belt 2010): false northing 600 km, easting 200 km at 127E, 38N
    e, n = Plane.for_drive("EPSG:5186", lat, lon).to_grid([38.0], [127.0])
    assert e[0] == pytest.approx(200000.0, abs=1e-3) and n[0] == pytest.approx(600000.0, abs=1e-3)
    # UTM zone 52N away from its central meridian (129E): true north is not grid north
    plane = Plane.for_drive("utm", lat, lon)
    gamma = plane.convergence_rad([37.4], [127.1])[0]
    assert math.degrees(gamma) == pytest.approx(-(127.1 - 129.0) * math.sin(math.radians(37.4)), abs=0.01)
    assert plane.true_heading_deg([plane.grid_yaw_rad([30.0], [37.4], [127.1])[0]], [37.4], [127.1])[0] == pytest.approx(30.0, abs=1e-9)


def test_projection_from_drive_toml(tmp_path, comma_drive_path):
    from rtkdr.replay import params_for_drive

    folder = tmp_path / "d"
    shutil.copytree(comma_drive_path, folder)
    with (folder / "drive.toml").open("a") as f:
        f.write('\n[projection]\ncrs = "utm"\n')
    p = params_for_drive(load_drive(folder))
    assert p.projection.crs == "utm"


def test_parquet_tables_read_like_the_csvs(tmp_path):
    """gnss.parquet / wheels.parquet (rtkdr convert --format parquet): the same skips, counts and fatal errors, by row."""
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    def table(name: str, **cols) -> Path:
        path = tmp_path / name
        pq.write_table(pa.table(cols), path)
        return path

    table("gnss.parquet", t_s=[1.0, 1.1], lat_deg=[37.4, 37.40001], lon_deg=[127.1, 127.1], fix=[4, 4], h_std_m=[0.02, 0.02])
    table("wheels.parquet", t_s=[1.0, 1.0, 1.01, 1.03, 1.03, 1.04], speed_mps=[5.0, 5.0, math.nan, 5.1, 5.2, 5.3],
          speed_kmh=[1.0] * 6)
    d = load_drive(tmp_path)
    assert [w.t_s for w in d.wheels] == [1.0, 1.03, 1.04] and len(d.gnss) == 2
    rep = next(r for r in d.reports if r.source == "wheels.parquet")
    assert rep.rejected["wheels.parquet: duplicate row"] == 1
    assert rep.rejected["wheels.parquet: empty or nan/inf required field 'speed_mps'"] == 1
    assert rep.rejected["wheels.parquet: repeated time stamp"] == 1
    assert rep.examples["wheels.parquet: duplicate row"] == ["row 2"]
    assert rep.records["wheels"] == 3 and "ignored columns speed_kmh" in rep.notes[0]
    table("wheels.parquet", t_s=[1.0, 2.0, 1.5], speed_mps=[5.0, 5.0, 5.0])
    with pytest.raises(DriveFormatError, match=r"wheels.parquet, column 't_s': time goes backwards at row 3"):
        load_drive(tmp_path)
    table("wheels.parquet", t_s=[1.0, 2.0], speed_mps=["5", "6"])
    with pytest.raises(DriveFormatError, match=r"column 'speed_mps' is not numeric"):
        load_drive(tmp_path)
    table("gnss.parquet", t_s=[1.0], lat_deg=[37.4])
    with pytest.raises(DriveFormatError, match=r"gnss.parquet, column 'lon_deg': missing required column"):
        load_drive(tmp_path)
    (tmp_path / "gnss.parquet").write_bytes(b"t_s,lat_deg\n1,2\n")
    with pytest.raises(DriveFormatError, match=r"gnss.parquet: not a parquet table"):
        load_drive(tmp_path)


def test_a_byte_order_mark_is_not_text_and_a_bad_byte_is_located(tmp_path):
    write(tmp_path, "wheels.csv", "t_s,speed_mps\n1.0,5.0\n")
    (tmp_path / "gnss.csv").write_bytes(b"\xef\xbb\xbf# Excel's CSV UTF-8\n" + GNSS_OK.encode())
    assert len(load_drive(tmp_path).gnss) == 2
    (tmp_path / "gnss.csv").write_bytes(GNSS_OK.encode() + b"1.2,37.4\xff,127.1,4,0.02\n")
    with pytest.raises(DriveFormatError, match=r"gnss.csv, line 4: not UTF-8 text: invalid start byte \(byte 0xff"):
        load_drive(tmp_path)


def test_the_folder_looks_for_every_raw_log_suffix_the_log_readers_read():
    """An NMEA log saved as .txt (GnssLogger, many Android apps) was never looked at when it was the only log."""
    from rtkdr.io import rawlogs
    from rtkdr.io.drive import RAW_LOG_SUFFIXES

    assert set(RAW_LOG_SUFFIXES) == set(rawlogs.GNSS_SUFFIXES + rawlogs.CAN_SUFFIXES + rawlogs.BAG_SUFFIXES + rawlogs.SNIFFED_SUFFIXES)


def test_an_nmea_log_saved_as_txt_is_the_folders_gnss(tmp_path):
    fixture = Path(__file__).parent / "fixtures" / "nmea" / "pixel6_gnsslogger.txt"
    shutil.copy(fixture, tmp_path / "pixel6_gnsslogger.txt")
    (tmp_path / "drive.toml").write_text('name = "pixel"\n', encoding="utf-8")
    d = load_drive(tmp_path)
    assert len(d.gnss) > 0 and "pixel6_gnsslogger.txt" in d.sources


def test_nmea_in_a_ubx_file_without_nav_fixes_is_read(tmp_path):
    """A u-blox log of CFG/ACK frames and NMEA (no NAV-PVT): its NMEA are the fixes, as the same bytes in a .nmea."""
    fixtures = Path(__file__).parent / "fixtures" / "nmea"
    (tmp_path / "rx.ubx").write_bytes((fixtures / "ublox_nofix_mixed.ubx").read_bytes() + (fixtures / "ublox7_gp_nmea.nmea").read_bytes())
    (tmp_path / "drive.toml").write_text('name = "mixed"\n', encoding="utf-8")
    d = load_drive(tmp_path)
    plain = tmp_path / "plain"
    plain.mkdir()
    shutil.copy(fixtures / "ublox7_gp_nmea.nmea", plain / "rx.nmea")
    (plain / "drive.toml").write_text('name = "plain"\n', encoding="utf-8")
    assert len(d.gnss) == len(load_drive(plain).gnss) == 2
    assert any("no UBX NAV fix in it" in n for r in d.reports for n in r.notes)

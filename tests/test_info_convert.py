"""rtkdr.io.inventory / rtkdr.io.convert and their commands on small made-up folders with known answers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.core.types import GnssFix, WheelSpeed, WheelTicks, YawRate
from rtkdr.io.convert import ConvertError, convert_drive, drive_tables
from rtkdr.io.drive import Drive, load_drive
from rtkdr.io.inventory import inventory, utc_iso

FIX = Path(__file__).parent / "fixtures" / "nmea"
T0 = 1_700_000_000.0  # 2023-11-14T22:13:20Z
runner = CliRunner()


def _write(path: Path, header: str, rows: list[str]) -> None:
    path.write_text(header + "\n" + "\n".join(rows) + "\n", encoding="utf-8")


def _gnss_rows(t: np.ndarray, fix: list[int] | None = None, h_std: float | None = 0.02) -> list[str]:
    fix = fix or [4] * len(t)
    return [f"{ti:.3f},{48 + 1e-6 * i:.9f},{11 + 1e-6 * i:.9f},500.0,{f},{'' if h_std is None else h_std}"
            for i, (ti, f) in enumerate(zip(t, fix))]


@pytest.fixture
def csv_drive(tmp_path) -> Path:
    """10 Hz GNSS with a 5 s hole, two bad rows; 100 Hz speed with a reverse part; no yaw rate, no IMU."""
    d = tmp_path / "csv-drive"
    d.mkdir()
    t = np.concatenate([T0 + 0.1 * np.arange(100), T0 + 15.0 + 0.1 * np.arange(100)])
    fix = [4] * 150 + [5] * 40 + [9] * 10  # 9: a code the format does not name
    rows = _gnss_rows(t, fix)
    rows.insert(3, f"{T0 + 0.25:.3f},,11.0,500.0,4,0.02")  # empty required lat: skipped, counted
    rows.insert(7, "1.0,2.0")  # wrong number of fields: skipped, counted
    _write(d / "gnss.csv", "t_s,lat_deg,lon_deg,height_m,fix,h_std_m", rows)
    tw = T0 + 0.01 * np.arange(2000)
    speed = np.where(np.arange(2000) < 1500, 10.0, -1.0)  # the last 500 records reversing (signed speed)
    rev = (np.arange(2000) >= 1800).astype(int)  # ... 200 of them also flagged
    _write(d / "wheels.csv", "t_s,speed_mps,reverse", [f"{a:.3f},{v},{r}" for a, v, r in zip(tw, speed, rev)])
    return d


def test_inventory_counts_gaps_rejections_and_notes(csv_drive):
    inv = inventory(csv_drive)
    g = inv.stream("gnss")
    assert g.n == 200 and g.sources == ("gnss.csv",) and not g.recorded_order
    assert g.rate_hz == pytest.approx(10.0)
    assert g.n_gaps == 1 and g.max_gap_s == pytest.approx(15.0 - 9.9) and g.gap_threshold_s == pytest.approx(0.3)
    assert g.duration_s == pytest.approx(24.9)
    assert g.start_utc == "2023-11-14T22:13:20.000Z" and g.end_utc == utc_iso(T0 + 24.9)
    assert inv.gnss_quality.histogram() == {4: 150, 5: 40, 9: 10}
    assert [f.name for f in inv.gnss_quality.fixes] == ["rtk fixed", "rtk float", "unknown (9)"]
    assert sum(f.share for f in inv.gnss_quality.fixes) == pytest.approx(1.0)
    assert inv.gnss_quality.h_std_median_m == pytest.approx(0.02) and inv.gnss_quality.n_h_std == 200
    assert inv.wheels.form == "speed" and inv.wheels.n_reverse == 500 and inv.wheels.reverse_share == pytest.approx(0.25)
    reasons = {r.reason: r for r in inv.rejections}
    empty = reasons["gnss.csv: empty required field 'lat_deg'"]
    assert empty.count == 1 and empty.source == "gnss.csv" and empty.examples == ("line 5",)
    assert reasons["gnss.csv: wrong number of fields"].count == 1 and inv.n_rejected == 2
    assert inv.stream("imu") is None and inv.stream("yaw_rate") is None
    notes = " | ".join(inv.notes)
    assert "no IMU: level road assumed" in notes and "no yaw-rate sensor and no IMU gyro_z" in notes
    assert "no reference.csv" in notes and "no speed source" not in notes


def test_info_command_tables_and_json(csv_drive, tmp_path):
    out = tmp_path / "inv.json"
    res = runner.invoke(app, ["info", str(csv_drive), "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "streams (UTC, 2023-11-14)" in res.output and "22:13:20.000Z" in res.output
    assert "rejected records (2)" in res.output and "line 5" in res.output
    assert "form speed (2000); reverse 500 records (25.0 %)" in res.output
    assert "absent: yaw_rate, imu, reference" in res.output

    def no_nan(name):
        raise AssertionError(f"JSON holds {name}")

    j = json.loads(out.read_text(), parse_constant=no_nan)  # nan written as null, not as NaN
    g = next(s for s in j["streams"] if s["name"] == "gnss")
    assert g["n_gaps"] == 1 and g["start_utc"] == "2023-11-14T22:13:20.000Z"
    assert j["gnss_quality"]["histogram"] == {"4": 150, "5": 40, "9": 10}
    assert j["wheels"]["form"] == "speed" and j["wheels"]["reverse_share"] == 0.25
    assert {r["reason"] for r in j["rejections"]} == {"gnss.csv: empty required field 'lat_deg'", "gnss.csv: wrong number of fields"}
    assert j["streams"][0]["rate_hz"] == pytest.approx(10.0)


def test_raw_log_streams_report_the_recorded_order(tmp_path):
    """Two overlapping NMEA logs: the second starts 4 min before the first ends (a backward clock jump)."""
    lines = (FIX / "pixel6_gnsslogger.txt").read_bytes().splitlines(keepends=True)
    (tmp_path / "a.nmea").write_bytes(b"".join(lines[40:]))
    (tmp_path / "b.nmea").write_bytes(b"".join(lines[:50]))
    inv = inventory(tmp_path)
    g = inv.stream("gnss")
    assert g.sources == ("a.nmea", "b.nmea") and g.recorded_order and g.n == 48
    assert g.n_jumps == 1  # as recorded; the sorted stream the run gets has none
    dup = next(r for r in inv.rejections if r.source == "streams")
    assert dup.reason == "gnss: exact duplicate record (removed)" and dup.count == 5 and len(dup.examples) == 3
    res = runner.invoke(app, ["info", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "gnss *" in res.output and "25 out-of-order records sorted" in res.output
    assert "exact duplicate record" in res.output and "t_s 1699400817.000000" in res.output


def test_info_on_a_missing_folder_is_a_friendly_error(tmp_path):
    res = runner.invoke(app, ["info", str(tmp_path / "nope")])
    assert res.exit_code == 2 and "not a drive folder" in res.output and "Traceback" not in res.output


def _drive(tmp_path: Path, **streams) -> Drive:
    base = dict(name="made-up", folder=tmp_path, config={}, gnss=[], wheels=[], yaw_rate=[], imu=[], reference=None, segments=[])
    return Drive(**{**base, **streams})


def test_tables_leave_out_what_the_format_cannot_hold(tmp_path):
    wheels = [WheelTicks(T0 + 0.01 * i, i, i, i, i) for i in range(10)] + [WheelSpeed(T0 + 0.5, 3.0)]
    yaw = [YawRate(T0, 0.1), YawRate(T0 + 0.0000004, 0.2), YawRate(T0 + 0.01, math.nan), YawRate(T0 + 0.02, 0.3)]
    gnss = [GnssFix(T0, 48.0, 11.0, fix=4, h_std_m=0.01), GnssFix(T0 + 1, 48.0, 11.0, fix=4, h_std_m=0.01)]
    tables, dropped = drive_tables(_drive(tmp_path, wheels=wheels, yaw_rate=yaw, gnss=gnss))
    assert len(tables["wheels"]) == 10 and [c.name for c in tables["wheels"].columns][1] == "fl_ticks"
    assert len(tables["yaw_rate"]) == 2
    got = {(d.table, d.reason): d.count for d in dropped}
    assert got == {
        ("wheels", "wheel records in form speed (wheels.csv holds one form: ticks)"): 1,
        ("yaw_rate", "missing yaw_rate_dps (a required column)"): 1,
        ("yaw_rate", "t_s repeats the previous record's at 1 us"): 1,
    }
    # optional columns without a single value are left out, those with values kept
    assert [c.name for c in tables["gnss"].columns] == ["t_s", "lat_deg", "lon_deg", "fix", "h_std_m"]
    np.testing.assert_allclose(tables["yaw_rate"].values["yaw_rate_dps"], np.degrees([0.1, 0.3]))


def test_convert_ticks_drive_round_trips_and_says_what_it_dropped(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    _write(src / "gnss.csv", "t_s,lat_deg,lon_deg,height_m,fix,h_std_m", _gnss_rows(T0 + np.arange(5.0)))
    _write(src / "wheels.csv", "t_s,fl_ticks,fr_ticks,rl_ticks,rr_ticks,reverse",
           [f"{T0 + 0.02 * i:.2f},{i},{i + 1},{i + 2},{65535 - i},{int(i > 100)}" for i in range(250)])
    _write(src / "imu.csv", "t_s,acc_x_mps2,gyro_y_dps", [f"{T0 + 0.01 * i:.2f},0.1,{0.001 * i:.3f}" for i in range(500)])
    (src / "drive.toml").write_text('[vehicle]\nticks_per_rev = 96\nwheel_circumference_m = 2.0\n', encoding="utf-8")
    out = tmp_path / "out"
    res = runner.invoke(app, ["convert", str(src), "-o", str(out)])
    assert res.exit_code == 0, res.output
    a, b = load_drive(src), load_drive(out)
    assert b.name == "src"  # the name came from the folder: kept in the output's drive.toml
    assert a.vehicle_overrides() == b.vehicle_overrides()
    assert np.array_equal(np.array(a.wheels, dtype=float), np.array(b.wheels, dtype=float))
    assert sum(w.reverse for w in b.wheels) == 149
    assert [c for c in (out / "imu.csv").read_text().splitlines()[1].split(",")] == ["t_s", "acc_x_mps2", "gyro_y_dps"]
    np.testing.assert_allclose(np.array(b.imu)[:, 5], np.array(a.imu)[:, 5], rtol=0, atol=1e-8)
    assert "yaw_rate: no records, no table written" in res.output


def test_convert_refuses_to_mix_with_an_existing_folder(tmp_path, csv_drive):
    out = tmp_path / "out"
    out.mkdir()
    (out / "imu.csv").write_text("t_s,acc_x_mps2\n1,2\n")  # stale table of another drive
    (out / "notes.md").write_text("mine")
    res = runner.invoke(app, ["convert", str(csv_drive), "-o", str(out)])
    assert res.exit_code == 2 and "not empty (--force" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["convert", str(csv_drive), "-o", str(out), "--force"])
    assert res.exit_code == 0, res.output
    assert not (out / "imu.csv").exists() and (out / "notes.md").read_text() == "mine"
    assert load_drive(out).imu == []
    with pytest.raises(ConvertError, match="is the drive folder itself"):
        convert_drive(csv_drive, csv_drive)
    res = runner.invoke(app, ["convert", str(csv_drive), "-o", str(tmp_path / "x"), "--format", "hdf5"])
    assert res.exit_code == 2 and "unknown format 'hdf5'" in res.output
    assert not (tmp_path / "x").exists()  # nothing written before the format was checked


def test_a_parquet_folder_from_convert_reads_back_as_the_csv_one(tmp_path, comma_drive_path):
    """`rtkdr convert --format parquet`: info and run read the folder it writes, and the track is the same bytes."""
    pytest.importorskip("pyarrow")
    out = tmp_path / "pq"
    res = runner.invoke(app, ["convert", str(comma_drive_path), "-o", str(out), "--format", "parquet"])
    assert res.exit_code == 0, res.output
    assert (out / "gnss.parquet").exists() and not (out / "gnss.csv").exists()
    res = runner.invoke(app, ["info", str(out)])
    assert res.exit_code == 0, res.output
    assert "gnss.parquet" in res.output or "579" in res.output
    tracks = []
    for folder in (comma_drive_path, out):
        track = tmp_path / f"{Path(folder).name}.csv"
        res = runner.invoke(app, ["run", str(folder), "-o", str(track)])
        assert res.exit_code == 0, res.output
        tracks.append(track.read_bytes())
    assert tracks[0] == tracks[1]
    assert "gnss.parquet: read gnss 579" in res.output


def test_a_converted_folder_still_loads_once_a_raw_log_is_added(tmp_path, comma_drive_path):
    """convert does not copy can.log, so drive.toml's [can] log = "can.log" is kept as a comment: adding an NMEA log
    later (an extra receiver) must not make the folder unreadable."""
    out = tmp_path / "conv"
    assert runner.invoke(app, ["convert", str(comma_drive_path), "-o", str(out)]).exit_code == 0
    (out / "imu.csv").unlink()  # a stream without a table: the raw logs are looked at
    (out / "extra.nmea").write_bytes((Path(__file__).parent / "fixtures" / "nmea" / "ublox7_gp_nmea.nmea").read_bytes())
    res = runner.invoke(app, ["info", str(out)])
    assert res.exit_code == 0, res.output
    assert '# not copied by rtkdr convert: log = "can.log"' in (out / "drive.toml").read_text(encoding="utf-8")

"""The rtkdr command as a new user runs it."""

import json

import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app

runner = CliRunner()


def test_run_then_eval(tmp_path, comma_drive_path):
    track = tmp_path / "track.csv"
    res = runner.invoke(app, ["run", str(comma_drive_path), "-o", str(track), "--set", "validation.max_error_m=0.8"])
    assert res.exit_code == 0, res.output
    assert "4974 rows" in res.output
    header = [l for l in track.read_text().splitlines() if not l.startswith("#")][0].split(",")
    assert header[:6] == ["t_s", "lat_deg", "lon_deg", "heading_deg", "h_std_m", "mode"]
    assert {"slope_deg", "yaw_offset_dps", "mount_pitch_deg", "validation_error_m", "gnss_trusted"} <= set(header)
    out_json = tmp_path / "m.json"
    png = tmp_path / "lat.png"
    res = runner.invoke(app, ["eval", str(track), str(comma_drive_path), "--json", str(out_json), "--plot", str(png)])
    assert res.exit_code == 0, res.output
    # a single-point drive: the fused track is GNSS+DR, not RTK+DR (issue 26)
    assert "GNSS only (single point)" in res.output and "GNSS+DR" in res.output and "lateral RMS" in res.output
    assert "RTK" not in res.output
    m = json.loads(out_json.read_text())
    assert 0.1 < m["fused"]["lateral"]["rms_m"] < 0.45
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_unknown_parameter_is_a_friendly_error(comma_drive_path, tmp_path):
    res = runner.invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path / "t.csv"), "--set", "validation.max_eror_m=1"])
    assert res.exit_code == 2
    assert "unknown parameter 'validation.max_eror_m'" in res.output
    assert "Traceback" not in res.output


def test_bad_drive_is_a_friendly_error(tmp_path):
    (tmp_path / "gnss.csv").write_text("t_s,lat_deg\n1,2\n")
    res = runner.invoke(app, ["run", str(tmp_path), "-o", str(tmp_path / "t.csv")])
    assert res.exit_code == 2
    assert "gnss.csv, line 1" in res.output and "lon_deg" in res.output


def test_params_lists_units_and_round_trips_as_toml(tmp_path):
    res = runner.invoke(app, ["params"])
    assert res.exit_code == 0
    assert "[validation]" in res.output and "\nmax_error_m = 0.5  # [m] in " in res.output and "deg/s" in res.output
    res = runner.invoke(app, ["params", "--toml", "--set", "drift.window_s=3"])
    assert res.exit_code == 0
    p = tmp_path / "p.toml"
    p.write_text(res.output)
    from rtkdr.core import Params

    assert Params.from_toml(p).drift.window_s == 3.0


def test_demo_writes_its_report(tmp_path):
    out = tmp_path / "demo"
    res = runner.invoke(app, ["demo", "--out", str(out)])
    assert res.exit_code == 0, res.output
    for name in ("track.csv", "track_outage.csv", "track_outage_smoothed.csv", "track_metrics.json", "track_lateral.png", "summary.md"):
        assert (out / name).exists(), name
    summary = (out / "summary.md").read_text()
    # issue 14: both runs, the outage one first, and the drift plot; the baseline named after its fixes
    assert summary.index("30 s GNSS outage") < summary.index("## as recorded") and "drift.png" in summary
    assert "RTK only" not in summary and "GNSS only (single point)" in summary and "no position for 5" in summary
    page = (out / "report.html").read_text()
    assert page.index('id="drift-png"') < page.index('id="run-0"') < page.index('id="run-1"') < page.index('id="run-2"')
    # the viewer shows 4 positions at most: reference, GNSS only and the outage run beside its smoothed version
    assert "GNSS+DR (30 s GNSS outage mid-drive)" in page and "GNSS+DR (30 s GNSS outage, smoothed offline" in page
    assert "RTK+DR" not in page and "RTK only" not in page
    smoothed = json.loads((out / "track_outage_smoothed_metrics.json").read_text())
    forward = json.loads((out / "track_outage_metrics.json").read_text())
    assert smoothed["fused"]["lateral"]["max_m"] < 0.5 * forward["fused"]["lateral"]["max_m"]  # the outage closes from both ends
    assert (out / "drift.png").stat().st_size > 10000
    # the README's figures for this demo are the ones it writes (they had gone stale: 5.5 -> 0.95 m against 2.84 -> 0.92)
    import re

    from test_readme import README

    said = re.search(r"largest error through the outage\s+falls from ([\d.]+) m to ([\d.]+) m", README)
    rows = re.findall(r"\[outage 512 m\] max error \[m\] / drift \[%\] \| no position for 512 m \| ([\d.]+) / ", summary)
    assert said and len(rows) == 2, (said, rows)
    assert float(said.group(1)) == pytest.approx(float(rows[0]), abs=0.1) and float(said.group(2)) == pytest.approx(float(rows[1]), abs=0.1)


def test_run_and_eval_print_what_their_readers_ignored(tmp_path, comma_drive_path):
    """A renamed column (acc_x for acc_x_mps2) is named by `rtkdr run`, and a track's unreadable row by `rtkdr eval`."""
    import shutil

    drive = tmp_path / "drive"
    shutil.copytree(comma_drive_path, drive)
    imu = drive / "imu.csv"
    imu.write_text(imu.read_text().replace("t_s,acc_x_mps2,", "t_s,acc_x,", 1))
    track = tmp_path / "track.csv"
    res = runner.invoke(app, ["run", str(drive), "-o", str(track)])
    assert res.exit_code == 0, res.output
    assert "note: imu.csv: ignored columns acc_x" in res.output
    track.write_text(track.read_text() + "garbage,,,\n")
    res = runner.invoke(app, ["eval", str(track), str(drive)])
    assert res.exit_code == 0, res.output
    assert "track.csv: read" in res.output and "skipped 1 x track.csv: wrong number of fields" in res.output


def test_a_wrong_fusion_name_is_the_fusion_options_error(tmp_path, comma_drive_path):
    res = runner.invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path / "t.csv"), "--fusion", "kalman"])
    assert res.exit_code == 2 and "--fusion" in res.output and "'kalman' is not one of ekf | paper" in res.output
    assert "--set" not in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["run", str(comma_drive_path / "gnss.csv"), "-o", str(tmp_path / "t.csv")])
    assert res.exit_code == 2 and "not a drive folder (a file; give the folder that holds it)" in res.output


def test_a_misnamed_table_and_a_missing_yaw_rate_are_said(tmp_path, comma_drive_path):
    import shutil

    drive = tmp_path / "typo"
    shutil.copytree(comma_drive_path, drive, ignore=shutil.ignore_patterns("can.log", "*.dbc"))
    (drive / "yaw_rate.csv").rename(drive / "yawrate.csv")
    (drive / "imu.csv").rename(drive / "IMU.csv")
    toml = drive / "drive.toml"
    toml.write_text(toml.read_text().split("[can]")[0], encoding="utf-8")  # the CAN mapping without its log
    res = runner.invoke(app, ["run", str(drive), "-o", str(tmp_path / "t.csv")])
    assert res.exit_code == 0, res.output
    assert "yawrate.csv is not read: the yaw_rate table must be named yaw_rate.csv" in res.output
    assert "IMU.csv is not read: the imu table must be named imu.csv" in res.output
    assert "no yaw-rate sensor and no IMU gyro_z" in res.output
    res = runner.invoke(app, ["info", str(drive)])
    assert res.exit_code == 0 and "yawrate.csv is not read" in res.output, res.output

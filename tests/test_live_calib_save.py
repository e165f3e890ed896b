"""``--save-calib`` never replaces a calibration with a less certain one without evidence, and says what it saved
(issue 28.2: "--save-calib then stores the damaged values for the next drive")."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from test_live_common import DATA

from rtkdr.core import Calibration
from rtkdr.io.calib import (CalibrationFileError, CalibrationStd, choose_saved, load_calibration, load_calibration_std,
                            save_calibration)
from rtkdr.io.drive import load_drive
from rtkdr.live.feed import fix_sentences

RTKDR = [sys.executable, "-m", "rtkdr.cli.main"]
GOOD = (Calibration(math.radians(-0.41), 0.0, 1.0079, -0.14, learned=True), CalibrationStd(math.radians(0.004), 0.0003))


def test_a_less_certain_value_keeps_the_files_one_unless_far_from_it():
    near = (Calibration(math.radians(-0.43), 0.0, 0.9956, -0.13, True), CalibrationStd(math.radians(0.02), 0.004))
    cal, std, notes = choose_saved(GOOD, near)
    assert cal.yaw_offset_rps == GOOD[0].yaw_offset_rps and std.yaw_offset_rps == GOOD[1].yaw_offset_rps
    assert "yaw_offset -0.4100 deg/s +/- 0.0040 kept from the file" in notes[1]
    # 0.9956 is 3.1 sigma (hypot(0.0003, 0.004)) from 1.0079: evidence of a change (new tyres), taken and said
    assert cal.wheel_scale == 0.9956 and "evidence of a change" in notes[0]
    assert cal.gnss_latency_s == -0.13  # no confidence kept for the latency: this session's
    better = (Calibration(math.radians(-0.40), 0.0, 1.0081, -0.14, True), CalibrationStd(math.radians(0.003), 0.0002))
    cal, std, notes = choose_saved(GOOD, better)
    assert cal == better[0] and std == better[1] and all(n.endswith("(learned)") for n in notes)


def test_confidence_round_trips_and_old_files_have_none(tmp_path):
    save_calibration(GOOD[0], tmp_path / "c.json", std=GOOD[1])
    s = load_calibration_std(tmp_path / "c.json")
    assert s.wheel_scale == pytest.approx(0.0003) and s.yaw_offset_rps == pytest.approx(GOOD[1].yaw_offset_rps)
    body = json.loads((tmp_path / "c.json").read_text())
    assert body["wheel_scale_std"] == pytest.approx(0.0003) and body["yaw_offset_std_dps"] == pytest.approx(0.004)
    save_calibration(GOOD[0], tmp_path / "old.json")  # as rtkdr run saves it: no confidence
    s = load_calibration_std(tmp_path / "old.json")
    assert math.isnan(s.wheel_scale) and math.isnan(s.yaw_offset_rps)
    body["wheel_scale_std"] = -1.0
    (tmp_path / "bad.json").write_text(json.dumps(body))
    with pytest.raises(CalibrationFileError, match="wheel_scale_std"):
        load_calibration_std(tmp_path / "bad.json")


def test_live_save_calib_keeps_a_more_certain_file_and_says_so(tmp_path):
    """A 6-s session (its calibration is loose) saving over a settled calibration file: the file's values stay."""
    d = load_drive(DATA)
    t0 = d.gnss[0].t_s
    nmea = tmp_path / "gnss.nmea"
    nmea.write_bytes(b"".join(fix_sentences(g) for g in d.gnss if g.t_s < t0 + 6.0))
    can = tmp_path / "can.log"
    with open(DATA / "can.log", "rb") as f:
        can.write_bytes(b"".join(ln for ln in f if float(ln.split()[0][1:-1]) < t0 + 6.0))
    calib = tmp_path / "calib.json"
    save_calibration(GOOD[0], calib, std=GOOD[1])
    r = subprocess.run(RTKDR + ["live", "--gnss", f"file://{nmea}", "--can", f"file://{can}", "--drive-config",
                                str(DATA / "drive.toml"), "--speed", "0", "--calib", str(calib), "--save-calib", str(calib), "-q"],
                       capture_output=True, timeout=60)
    assert r.returncode == 0, r.stderr.decode()
    out = r.stdout.decode()
    assert f"wrote {calib}" in out.replace("\n", "") and "kept from the file" in out
    saved, saved_std = load_calibration(calib), load_calibration_std(calib)
    assert saved.wheel_scale == GOOD[0].wheel_scale and saved_std.wheel_scale == pytest.approx(GOOD[1].wheel_scale)
    assert saved.yaw_offset_rps == pytest.approx(GOOD[0].yaw_offset_rps, abs=1e-15)


def test_run_save_calib_writes_its_confidence(tmp_path):
    """`rtkdr run --save-calib` writes each value's 1-sigma as live does (it wrote null: any live session, however
    uncertain, then replaced the file)."""
    from typer.testing import CliRunner

    from rtkdr.cli.main import app

    calib = tmp_path / "car.json"
    res = CliRunner().invoke(app, ["run", str(DATA), "-o", str(tmp_path / "t.csv"), "--save-calib", str(calib)])
    assert res.exit_code == 0, res.output
    std = load_calibration_std(calib)
    # the Kalman fusion's 1-sigma after the 60 s drive: a few hundredths of a deg/s, about a thousandth of scale
    assert 0.0 < math.degrees(std.yaw_offset_rps) < 0.1 and 0.0 < std.wheel_scale < 0.01

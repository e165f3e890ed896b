"""rtkdr compare: two parameter sets on the bundled drive, side by side."""

from __future__ import annotations

import json

import pytest

from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.core import Params
from rtkdr.data import COMMA2K19_DRIVE
from rtkdr.io.drive import load_drive
from rtkdr.replay import params_for_drive
from rtkdr.sweep.compare import compare_on_drive, param_differences


def test_param_differences_lists_only_changed_keys():
    a = Params()
    b = a.with_overrides({"validation.max_error_m": 0.1, "drift.enabled": False})
    assert set(param_differences(a, b)) == {("validation.max_error_m", a.validation.max_error_m, 0.1), ("drift.enabled", True, False)}
    assert param_differences(a, a) == ()


def test_compare_cli_names_both_sets_and_their_numbers(tmp_path):
    pa_file = tmp_path / "loose.toml"
    pb_file = tmp_path / "tight.toml"
    # a parameter every fusion method reads: the antenna's lever arm (B says it is 1.5 m ahead of the rear axle)
    pa_file.write_text("[gnss]\nlever_arm_x_m = 0.0\n")
    pb_file.write_text("[gnss]\nlever_arm_x_m = 1.5\n")
    out_json = tmp_path / "cmp.json"
    res = CliRunner().invoke(
        app, ["compare", str(COMMA2K19_DRIVE), "--a", str(pa_file), "--b", str(pb_file), "--json", str(out_json)], env={"COLUMNS": "160"}
    )
    assert res.exit_code == 0, res.output
    text = res.output
    assert "parameters that differ" in text
    assert "gnss.lever_arm_x_m" in text and "0.0" in text and "1.5" in text
    assert "A (loose.toml)" in text and "B (tight.toml)" in text and "GNSS only (single point)" in text
    assert "lateral RMS [m]" in text

    # the printed numbers are the evaluations of the two runs
    drive = load_drive(COMMA2K19_DRIVE)
    c = compare_on_drive(
        drive,
        params_for_drive(drive, Params.from_toml(pa_file)),
        params_for_drive(drive, Params.from_toml(pb_file)),
    )
    assert f"{c.evaluation_a.fused.lateral.rms_m:.3f}" in text
    assert f"{c.evaluation_b.fused.lateral.rms_m:.3f}" in text
    assert f"{c.evaluation_a.rtk_only.lateral.rms_m:.3f}" in text

    data = json.loads(out_json.read_text())
    assert data["differences"] == [{"key": "gnss.lever_arm_x_m", "a": 0.0, "b": 1.5}]
    assert data["a"]["lat_rms_m"] == c.evaluation_a.fused.lateral.rms_m
    assert data["b"]["lat_rms_m"] == c.evaluation_b.fused.lateral.rms_m
    assert abs(data["b"]["lon_rms_m"] - data["a"]["lon_rms_m"]) > 0.5  # the track moves along the road by about the arm
    assert data["rtk_only"]["lat_rms_m"] == c.evaluation_a.rtk_only.lateral.rms_m


def test_compare_cli_set_overrides_and_json_to_stdout():
    res = CliRunner().invoke(app, ["compare", str(COMMA2K19_DRIVE), "--set-b", "scale.enabled=false", "--set-b", "ekf.initial_scale_std_frac=0.0001",
                                   "--json", "-"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert {d["key"] for d in data["differences"]} == {"scale.enabled", "ekf.initial_scale_std_frac"}
    # B may not learn the wheel scale (paper: controller off; ekf: the state pinned at 1): it stays 1, A's is learned
    assert data["b"]["cal_wheel_scale"] == pytest.approx(1.0, abs=1e-3) and abs(data["a"]["cal_wheel_scale"] - 1.0) > 3e-3


def test_compare_cli_bad_key_is_friendly():
    res = CliRunner().invoke(app, ["compare", str(COMMA2K19_DRIVE), "--set-a", "validation.max_eror_m=1"])
    assert res.exit_code == 2
    assert "unknown parameter" in res.output and "Traceback" not in res.output

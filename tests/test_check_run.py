"""Issue 26.1 in `rtkdr run`: a convention decided with high confidence is corrected and said (and the fused
track is then right against the reference), one that looks wrong but cannot be decided is exit 2 naming the
signal and the evidence (--accept-conventions goes on), and a consistent drive runs unchanged, byte for byte.

Issue 26's table rows 1-3 (yaw sign flipped; yaw rate in rad/s in the _dps column; wheels in km/h) are
test_table_rows_are_corrected_and_said (before: exit 0, no word, a fused track hundreds of metres off)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from check_drives import broken_copy
from test_check_conventions import BROKEN, GYRO_Z_FLIPPED, broken, sim_short  # noqa: F401 (fixtures)
from rtkdr.cli.main import app

runner = CliRunner()


def _run(folder, out, *extra):
    return runner.invoke(app, ["run", str(folder), "-o", str(out), *extra])


def _lateral_rms_m(track, folder, tmp_path) -> float:
    j = tmp_path / f"{folder.name}.json"
    result = runner.invoke(app, ["eval", str(track), str(folder), "--json", str(j)])
    assert result.exit_code == 0, result.output
    return json.loads(j.read_text())["fused"]["lateral"]["rms_m"]


@pytest.mark.parametrize("name, said", [
    ("yaw-flipped", "yaw rate: sign flipped: corrected for this run"),  # issue 26 table row 1
    ("yaw-rad", "yaw rate: holds rad/s (read as deg/s): corrected for this run"),  # row 2
    ("wheels-kmh", "wheel speed: km/h in the _mps columns: corrected for this run"),  # row 3
    ("wheels-mph", "wheel speed: mph in the _mps columns: corrected for this run"),
    ("imu-on-its-back", "IMU axes: axes are not the vehicle's"),
])
def test_table_rows_are_corrected_and_said(broken, name, said, tmp_path):
    out = tmp_path / f"{name}.csv"
    result = _run(broken[name], out)
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.split())
    assert said in text and "drive.toml" in text
    # the corrected run is as good as the unbroken drive's (RTK in the open: centimetres); the broken one was
    # metres to kilometres off
    assert _lateral_rms_m(out, broken[name], tmp_path) < 0.1


def test_an_undecided_convention_stops_the_run_with_the_evidence(comma_drive_path, tmp_path):
    """gyro z of the other sign than the yaw-rate sensor on 60 s of straight highway: the GNSS cannot say which
    of the two is wrong, so the run stops before the work (exit 2) unless --accept-conventions."""
    folder = broken_copy(comma_drive_path, tmp_path / "gz", imu_columns=GYRO_Z_FLIPPED)
    out = tmp_path / "t.csv"
    result = _run(folder, out)
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert ("IMU gyro z: yaw rate and gyro z disagree in sign; the GNSS course on this drive cannot say which one is flipped (turn spread 0.3 deg"
            in text and "slope -0.8" in text and "--accept-conventions" in text)
    assert "one of (not both): [vehicle] yaw_rate_scale = -1 or [imu] gyro_z_scale = -1" in text
    assert "Traceback" not in text and not out.exists()
    accepted = _run(folder, out, "--accept-conventions")
    assert accepted.exit_code == 0, accepted.output
    assert "not corrected (--accept-conventions)" in " ".join(accepted.output.split()) and out.exists()


def test_a_consistent_drive_runs_byte_identical(comma_drive_path, sim_short, tmp_path, monkeypatch):
    """The bundled drive and the short simulated one: the same track with the convention step as without it."""
    import rtkdr.cli.check as check_cli

    for folder in (comma_drive_path, sim_short):
        with_step = tmp_path / f"{folder.name}-with.csv"
        result = _run(folder, with_step)
        assert result.exit_code == 0, result.output
        assert "corrected for this run" not in result.output
        with monkeypatch.context() as m:
            m.setattr(check_cli, "conventions_for_run", lambda d, accept: d)
            without = tmp_path / f"{folder.name}-without.csv"
            assert _run(folder, without).exit_code == 0
        assert with_step.read_bytes() == without.read_bytes()

"""Issue 26.1: `rtkdr check` names every broken convention, on the bundled drive and on a short simulated one
(the first 150 s of urban-canyon seed 0: a roundabout and lights), and nothing on the unbroken drives."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from check_drives import broken_copy, simulate
from rtkdr.check import Check, Confidence, Conventions, Verdict, check_drive
from rtkdr.cli.main import app
from rtkdr.io.drive import load_drive

RAD = math.pi / 180.0
# the IMU mounted with its x up and its z backwards (a rotation about y): file x = vehicle z, file z = -vehicle x
IMU_ON_ITS_BACK = {"acc_x_mps2": ("acc_z_mps2", 1.0), "acc_y_mps2": ("acc_y_mps2", 1.0), "acc_z_mps2": ("acc_x_mps2", -1.0),
                   "gyro_x_dps": ("gyro_z_dps", 1.0), "gyro_y_dps": ("gyro_y_dps", 1.0), "gyro_z_dps": ("gyro_x_dps", -1.0)}
IMU_XY_SWAPPED = {"acc_x_mps2": ("acc_y_mps2", 1.0), "acc_y_mps2": ("acc_x_mps2", 1.0), "acc_z_mps2": ("acc_z_mps2", 1.0),
                  "gyro_x_dps": ("gyro_y_dps", 1.0), "gyro_y_dps": ("gyro_x_dps", 1.0), "gyro_z_dps": ("gyro_z_dps", 1.0)}
GYRO_Z_FLIPPED = {**{c: (c, 1.0) for c in ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2", "gyro_x_dps", "gyro_y_dps")}, "gyro_z_dps": ("gyro_z_dps", -1.0)}

BROKEN = {
    "yaw-flipped": dict(yaw_scale=-1.0),
    "yaw-rad": dict(yaw_scale=RAD),
    "wheels-kmh": dict(wheel_scale=3.6),
    "wheels-mph": dict(wheel_scale=1.0 / 0.44704),
    "imu-on-its-back": dict(imu_columns=IMU_ON_ITS_BACK),
}


@pytest.fixture(scope="session")
def sim_short(tmp_path_factory):
    full = simulate("urban-canyon", tmp_path_factory.mktemp("sim") / "uc0", 0)
    return broken_copy(full, tmp_path_factory.mktemp("sim") / "uc0-150s", cut_s=150.0)


@pytest.fixture(scope="session")
def broken(sim_short, tmp_path_factory):
    root = tmp_path_factory.mktemp("broken")
    return {name: broken_copy(sim_short, root / name, **kw) for name, kw in BROKEN.items()}


def _by_check(report):
    return {f.check: f for f in report.findings}


def test_the_bundled_drive_is_consistent(comma_drive_path):
    report = check_drive(load_drive(comma_drive_path))
    f = _by_check(report)
    assert report.exit_code == 0
    assert f[Check.WHEEL_SPEED].verdict == Verdict.OK and f[Check.WHEEL_SPEED].confidence == Confidence.HIGH
    assert 0.95 < f[Check.WHEEL_SPEED].numbers["factor"] < 1.05
    assert f[Check.IMU_AXES].verdict == Verdict.OK
    assert f[Check.CLOCK].verdict == Verdict.OK and f[Check.OVERLAP].verdict == Verdict.OK
    # 60 s of straight highway: the yaw sign is honestly not observable, and no alarm
    assert f[Check.YAW_RATE].verdict in (Verdict.OK, Verdict.UNKNOWN)
    assert abs(f[Check.TIME_OFFSET].numbers["lag_s"]) < 0.3
    assert not any(x.applies for x in report.findings) and report.correction().identity


def test_the_short_simulated_drive_is_consistent(sim_short):
    report = check_drive(load_drive(sim_short))
    f = _by_check(report)
    assert report.exit_code == 0 and report.toml_text() == ""
    for c in (Check.YAW_RATE, Check.WHEEL_SPEED, Check.IMU_AXES):
        assert f[c].verdict == Verdict.OK, f[c].line()
    assert abs(f[Check.YAW_RATE].numbers["slope"] - 1.0) < 0.05


@pytest.mark.parametrize("name, check, summary, key, value", [
    ("yaw-flipped", Check.YAW_RATE, "sign flipped", "yaw_rate_scale", -1.0),
    ("yaw-rad", Check.YAW_RATE, "rad/s", "yaw_rate_scale", 1.0 / RAD),
    ("wheels-kmh", Check.WHEEL_SPEED, "km/h", "wheel_speed_scale", 1.0 / 3.6),
    ("wheels-mph", Check.WHEEL_SPEED, "mph", "wheel_speed_scale", 0.44704),
    ("imu-on-its-back", Check.IMU_AXES, "-z,y,x", "axes", "-z,y,x"),
])
def test_check_names_each_broken_convention(broken, name, check, summary, key, value):
    report = check_drive(load_drive(broken[name]))
    f = _by_check(report)[check]
    assert f.verdict == Verdict.FIXABLE and f.confidence == Confidence.HIGH, f.line()
    assert summary in f.summary
    (line,) = f.toml
    assert line.key == key
    assert line.value == value if isinstance(value, str) else math.isclose(line.value, value, rel_tol=1e-4)
    others = [x for x in report.findings if x.check != check]
    assert not any(x.needs_a_human or x.applies for x in others), [x.line() for x in others if x.needs_a_human or x.applies]


def test_the_printed_drive_toml_lines_fix_the_drive(broken):
    """The lines `check` prints, appended to the folder's drive.toml, make the folder consistent."""
    for name in ("yaw-rad", "wheels-kmh", "imu-on-its-back"):
        folder = broken[name]
        report = check_drive(load_drive(folder))
        toml = (folder / "drive.toml").read_text()
        for section, body in (chunk.split("\n", 1) for chunk in report.toml_text().split("\n\n")):
            head = f"{section}\n"
            toml = toml.replace(head, head + body + "\n", 1) if head in toml else f"{toml}\n{head}{body}\n"
        fixed_folder = folder.parent / f"{name}-fixed"
        fixed_folder.mkdir()
        for p in folder.iterdir():
            (fixed_folder / p.name).write_bytes(p.read_bytes())
        (fixed_folder / "drive.toml").write_text(toml)
        again = check_drive(load_drive(fixed_folder))
        assert again.exit_code == 0 and again.toml_text() == "", [f.line() for f in again.findings]


def test_imu_axes_swapped_and_gyro_z_flipped_on_the_bundled_drive(comma_drive_path, tmp_path):
    """The real phone IMU (all six columns): x and y swapped is found from the forward acceleration; a gyro z of
    the other sign from the yaw-rate sensor's turns (60 s of highway: enough for a rate, not for a course)."""
    swapped = check_drive(load_drive(broken_copy(comma_drive_path, tmp_path / "xy", imu_columns=IMU_XY_SWAPPED)))
    f = _by_check(swapped)[Check.IMU_AXES]
    assert f.verdict == Verdict.FIXABLE and f.correction.imu_axes.startswith("y,"), f.line()
    flipped = check_drive(load_drive(broken_copy(comma_drive_path, tmp_path / "gz", imu_columns=GYRO_Z_FLIPPED)))
    g = _by_check(flipped)[Check.GYRO_Z]
    # which of the two is flipped, the GNSS course of 60 s of highway cannot tell: both named, neither applied
    assert g.verdict == Verdict.SUSPECT and "disagree in sign" in g.summary and not g.applies and g.toml == (), g.line()
    assert [(t.section, t.key, t.value) for t in g.alternatives] == [("vehicle", "yaw_rate_scale", -1.0), ("imu", "gyro_z_scale", -1.0)]
    assert g.numbers["slope"] < -0.5


def test_no_overlap_and_millisecond_stamps_are_named(sim_short, tmp_path):
    ms = check_drive(load_drive(broken_copy(sim_short, tmp_path / "ms", stamp_scale={"wheels": 1000.0})))
    # the reader converts ms stamps (with a note); either way the streams end up on one clock or are named
    clock = _by_check(ms)[Check.CLOCK]
    assert clock.verdict == Verdict.OK or "milliseconds" in clock.summary
    day = check_drive(load_drive(broken_copy(sim_short, tmp_path / "day", stamp_scale={"gnss": 1.0 + 86400.0 / 1.718e9})))
    f = _by_check(day)[Check.OVERLAP]
    assert f.verdict == Verdict.WRONG and "does not overlap" in f.summary and "days" in f.evidence
    assert day.exit_code == 1


def test_conventions_compose_and_apply(comma_drive_path):
    d = load_drive(comma_drive_path)
    assert Conventions().apply(d) is d
    c = Conventions(yaw_rate_scale=-1.0, imu_axes="-z,y,x").then(Conventions(yaw_rate_scale=-1.0, imu_axes="z,y,-x"))
    assert c.identity
    flipped = Conventions(yaw_rate_scale=-2.0, wheel_speed_scale=0.5).apply(d)
    assert flipped.yaw_rate[10].yaw_rate_rps == -2.0 * d.yaw_rate[10].yaw_rate_rps
    assert flipped.wheels[10].rl_mps == 0.5 * d.wheels[10].rl_mps


def test_drive_toml_keys_are_applied_when_loading(broken, tmp_path):
    src = broken["yaw-flipped"]
    dst = tmp_path / "keyed"
    dst.mkdir()
    for p in src.iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    toml = (dst / "drive.toml").read_text().replace("[vehicle]\n", "[vehicle]\nyaw_rate_scale = -1\n", 1)
    (dst / "drive.toml").write_text(toml)
    a, b = load_drive(src), load_drive(dst)
    assert b.yaw_rate[100].yaw_rate_rps == -a.yaw_rate[100].yaw_rate_rps
    assert _by_check(check_drive(b))[Check.YAW_RATE].verdict == Verdict.OK
    (dst / "drive.toml").write_text(toml.replace("[vehicle]\n", "[imu]\naxes = \"x,x,z\"\n\n[vehicle]\n", 1))
    result = CliRunner().invoke(app, ["check", str(dst)])
    assert result.exit_code == 2 and "axes" in result.output and "Traceback" not in result.output


def test_cli_check_table_json_and_exit_codes(broken, tmp_path):
    out = tmp_path / "f.json"
    result = CliRunner().invoke(app, ["check", str(broken["wheels-kmh"]), "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "km/h" in result.output and "wheel_speed_scale = 0.277778" in result.output
    data = json.loads(out.read_text())
    (wheel,) = [f for f in data["findings"] if f["check"] == "wheel speed"]
    assert wheel["verdict"] == "fixable" and wheel["corrected_by_run"] is True
    assert 3.4 < wheel["numbers"]["factor"] < 3.8


def test_tick_counters_wrapping_at_different_times_read_the_true_speed():
    """Two rear counters wrapping (1024) at different samples: each is unwrapped before their mean (the mean of
    the raw counters jumped by half the wrap whenever one had wrapped and the other not: 1.95 x the GNSS speed on
    every simulated 30 m/s ticks drive)."""
    from types import SimpleNamespace

    from rtkdr.check.signals import vehicle_speed
    from rtkdr.core.types import WheelTicks

    tpr, circ, wrap = 96, 2.05, 1024
    t = [0.01 * k for k in range(300)]
    ticks_per_s = 30.0 / circ * tpr  # 30 m/s
    wheels = [WheelTicks(t_s=tk, fl_ticks=0.0, fr_ticks=0.0, rl_ticks=float(int(ticks_per_s * tk) % wrap),
                         rr_ticks=float(int(ticks_per_s * tk + 300) % wrap)) for tk in t]
    drive = SimpleNamespace(wheels=wheels, config={"vehicle": {"ticks_per_rev": tpr, "wheel_circumference_m": circ, "ticks_wrap": wrap}})
    _, v, form = vehicle_speed(drive)
    assert form == "ticks"
    v = v[np.isfinite(v)]
    assert abs(np.median(v) - 30.0) < 0.2 and v.max() < 31.0

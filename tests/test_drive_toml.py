"""Issue 14: every drive.toml section validated: unknown key -> the known keys; wrong type -> file, section, key, expected type."""

from __future__ import annotations

import shutil

import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.io.drive import load_drive
from rtkdr.io.drive_toml import SCHEMA
from rtkdr.io.errors import DriveFormatError

BASE = 'name = "t"\n[vehicle]\ntrack_width_m = 1.57\n[gnss]\nhas_std = false\n'


@pytest.fixture()
def folder(tmp_path, comma_drive_path):
    d = tmp_path / "d"
    d.mkdir()
    for name in ("gnss.csv", "wheels.csv", "yaw_rate.csv"):
        shutil.copy(comma_drive_path / name, d / name)
    return d


@pytest.mark.parametrize("section, typo", [("vehicle", "track_widht_m"), ("gnss", "has_sdt"), ("imu", "rate_hx"), ("projection", "csr"), ("sim", "sede")])
def test_unknown_key_lists_the_known_keys(folder, section, typo):
    (folder / "drive.toml").write_text(f"[{section}]\n{typo} = 1\n")
    with pytest.raises(DriveFormatError) as e:
        load_drive(folder)
    msg = str(e.value)
    assert "drive.toml" in msg and f"section [{section}]: unknown key '{typo}'" in msg
    assert "known keys: " + ", ".join(SCHEMA[section]) in msg


def test_unknown_top_level_key_and_section(folder):
    (folder / "drive.toml").write_text('nmae = "x"\n')
    with pytest.raises(DriveFormatError, match=r"top level .*unknown key 'nmae'; known keys: name, description"):
        load_drive(folder)
    (folder / "drive.toml").write_text("[vehical]\ntrack_width_m = 1.5\n")
    with pytest.raises(DriveFormatError, match=r"unknown section \[vehical\]; known sections: \[vehicle\]"):
        load_drive(folder)


@pytest.mark.parametrize(
    "text, expect",
    [
        ('[vehicle]\ntrack_width_m = "wide"\n', "section [vehicle], key 'track_width_m' = 'wide': expected number, got str"),
        ("[gnss]\nhas_std = 1\n", "section [gnss], key 'has_std' = 1: expected true/false, got int"),
        ("[gnss]\nleap_seconds = 18.5\n", "section [gnss], key 'leap_seconds' = 18.5: expected integer, got float"),
        ("[projection]\ncrs = 5186\n", "section [projection], key 'crs' = 5186: expected text, got int"),
        ("name = 3\n", "key 'name' = 3: expected text, got int"),
        ("[vehicle]\ntrack_width_m = -1.0\n", "key 'track_width_m' = -1.0: must be > 0"),
        ('vehicle = "rav4"\n', "'vehicle' must be a table [vehicle]"),
    ],
)
def test_wrong_type_names_file_section_key_and_type(folder, text, expect):
    (folder / "drive.toml").write_text(text)
    with pytest.raises(DriveFormatError) as e:
        load_drive(folder)
    assert str(folder / "drive.toml") in str(e.value) and expect in str(e.value)


def test_run_reports_it_in_one_line(folder, tmp_path):
    (folder / "drive.toml").write_text('[vehicle]\ntrack_width_m = "wide"\n')
    r = CliRunner().invoke(app, ["run", str(folder), "-o", str(tmp_path / "t.csv")])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "expected number, got str" in r.output.replace("\n", "")


def test_the_bundled_and_fixture_drive_tomls_are_valid(comma_drive_path):
    from pathlib import Path

    import rtkdr

    for d in (comma_drive_path, Path(rtkdr.__file__).parent / "data" / "comma2k19-rav4-highway", Path(__file__).parent / "data" / "rtklib-drive-0708"):
        assert load_drive(d).config["name"]


@pytest.mark.parametrize("form", ["speed", "four", "ticks"])
def test_a_simulated_drive_toml_is_valid(tmp_path, form):
    from rtkdr.io.drive_toml import validate_drive_toml
    from rtkdr.sim import GNSS_PROFILES, VEHICLE_PROFILES, SimParams
    from rtkdr.sim.drive import _drive_toml
    from rtkdr.sim.params import apply_overrides

    p = apply_overrides(SimParams(), {"wheels.form": form})
    for gp in GNSS_PROFILES.values():
        for vp in VEHICLE_PROFILES.values():
            validate_drive_toml(_drive_toml("highway", 1, p, "test", gp, vp), tmp_path / "drive.toml")

"""Drive folders: format (DRIVE_FORMAT.md), determinism, lane map, the CLI."""

from __future__ import annotations

import csv
import hashlib
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from rtkdr.cli.simulate import register
from rtkdr.sim import ParamError, list_scenarios, simulate, write_drive
from rtkdr.sim.scenarios import PRESETS

REQUIRED = {
    "gnss.csv": ["t_s", "lat_deg", "lon_deg", "height_m", "fix", "h_std_m", "std_north_m", "std_east_m"],
    "wheels.csv": ["t_s", "fl_mps", "fr_mps", "rl_mps", "rr_mps", "reverse"],
    "yaw_rate.csv": ["t_s", "yaw_rate_dps"],
    "imu.csv": ["t_s", "acc_x_mps2", "acc_z_mps2", "gyro_y_dps"],
    "reference.csv": ["t_s", "lat_deg", "lon_deg", "height_m", "heading_deg", "speed_mps", "lane_id"],
    "segments.csv": ["t_start_s", "t_end_s", "label"],
}
FILES = [*REQUIRED, "drive.toml", "truth_sensors.json", "lanes.geojson"]


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open() as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))
    return rows[0], rows[1:]


def _hashes(folder: Path) -> dict[str, str]:
    return {name: hashlib.sha256((folder / name).read_bytes()).hexdigest() for name in FILES}


@pytest.fixture(scope="module")
def preset_folders(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("presets")
    return {name: write_drive(simulate(name, seed=7), root / name) for name in PRESETS}


@pytest.mark.parametrize("name", list(PRESETS))
def test_preset_folder_parses(preset_folders, name):
    folder = preset_folders[name]
    for file in FILES:
        assert (folder / file).is_file(), file
    for file, required in REQUIRED.items():
        header, rows = _read_csv(folder / file)
        assert header[: len(required)] == required or set(required) <= set(header), (file, header)
        assert len(rows) > (2 if file == "segments.csv" else 10)
        if file != "segments.csv":
            t = np.array([float(r[0]) for r in rows])
            assert np.all(np.diff(t) > 0), f"{file}: t_s not increasing"
            assert 1.7e9 < t[0] < 1.8e9  # unix seconds
    g_head, g_rows = _read_csv(folder / "gnss.csv")
    lat = np.array([float(r[g_head.index("lat_deg")]) for r in g_rows])
    fix = {int(r[g_head.index("fix")]) for r in g_rows}
    assert fix <= {1, 4, 5} and 4 in fix
    assert 36.0 < lat.min() and lat.max() < 38.0  # Korea
    r_head, r_rows = _read_csv(folder / "reference.csv")
    t_ref = np.array([float(r[0]) for r in r_rows])
    assert np.allclose(np.diff(t_ref), 0.05)  # 20 Hz truth
    heading = np.array([float(r[r_head.index("heading_deg")]) for r in r_rows])
    assert heading.min() >= 0.0 and heading.max() < 360.0
    assert all(r[r_head.index("lane_id")] for r in r_rows)
    toml = tomllib.loads((folder / "drive.toml").read_text())
    assert toml["name"] and toml["description"] and toml["vehicle"]["track_width_m"] > 0 and "has_std" in toml["gnss"]
    truth = json.loads((folder / "truth_sensors.json").read_text())
    for key in ("scale_factor", "latency_s", "noise_mps"):
        assert key in truth["wheels"]
    for key in ("offset_start_dps", "offset_end_dps", "drift_rw_dps_per_sqrt_s", "offset_knots_t_s", "latency_s"):
        assert key in truth["yaw_rate"]
    assert "mount_pitch_deg" in truth["imu"] and truth["seed"] == 7 and truth["scenario"] == name
    assert "params" in truth and "route" in truth["params"]
    # >= 5 min of driving with RTK fixed (parking may be shorter)
    fixed_s = sum(1 for r in g_rows if r[g_head.index("fix")] == "4") / truth["gnss"]["rate_hz"]
    assert fixed_s >= (150.0 if name == "parking" else 300.0)


@pytest.mark.parametrize("name", list(PRESETS))
def test_preset_folder_loads_with_drive_reader(preset_folders, name):
    drive_mod = pytest.importorskip("rtkdr.io.drive")
    drive = drive_mod.load_drive(preset_folders[name])
    assert drive.gnss and drive.wheels and drive.yaw_rate and drive.imu
    assert drive.reference is not None and drive.segments


def test_lane_map_format(preset_folders):
    lanes = json.loads((preset_folders["open-highway"] / "lanes.geojson").read_text())
    assert lanes["type"] == "FeatureCollection"
    assert lanes["properties"] == {"format": "rtkdr-lanes", "version": 1}
    lane_feats = [f for f in lanes["features"] if f["properties"]["kind"] == "lane"]
    bounds = [f for f in lanes["features"] if f["properties"]["kind"] == "boundary"]
    assert lane_feats and bounds
    assert {f["properties"]["style"] for f in bounds} == {"solid", "dashed"}
    geod = __import__("pyproj").Geod(ellps="WGS84")
    for f in lane_feats:
        p = f["properties"]
        assert p["lane_id"] == f"{p['road_id']}/{p['index']}" and p["width_m"] == 3.5
        lon, lat = np.array(f["geometry"]["coordinates"]).T
        _, _, step = geod.inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
        assert np.max(step) <= 2.0
    # the truth drives on the centreline of the lane reference.csv names
    header, rows = _read_csv(preset_folders["open-highway"] / "reference.csv")
    by_id = {f["properties"]["lane_id"]: np.array(f["geometry"]["coordinates"]) for f in lane_feats}
    for r in rows[:: len(rows) // 50]:
        line = by_id[r[header.index("lane_id")]]
        lon, lat = float(r[header.index("lon_deg")]), float(r[header.index("lat_deg")])
        _, _, d = geod.inv(np.full(len(line), lon), np.full(len(line), lat), line[:, 0], line[:, 1])
        assert np.min(d) < 1.0  # within half a point spacing of the centreline


def test_same_seed_same_bytes_different_seed_differs(tmp_path):
    a = _hashes(write_drive(simulate("parking", seed=11), tmp_path / "a"))
    b = _hashes(write_drive(simulate("parking", seed=11), tmp_path / "b"))
    c = _hashes(write_drive(simulate("parking", seed=12), tmp_path / "c"))
    assert a == b
    for name in ("gnss.csv", "wheels.csv", "yaw_rate.csv", "imu.csv", "truth_sensors.json"):
        assert a[name] != c[name], name


def test_overrides_change_what_they_say():
    sim = simulate("hills", seed=0, overrides={"gnss.rate_hz": 2, "yaw.offset_dps": 0.3, "wheels.form": "ticks"})
    t = sim.tables["gnss.csv"].columns["t_s"]
    assert np.allclose(np.diff(t), 0.5)
    assert sim.truth_sensors["yaw_rate"]["offset_start_dps"] == 0.3
    cols = sim.tables["wheels.csv"].columns
    assert "fl_ticks" in cols and cols["fl_ticks"].max() < 2**16
    assert np.any(np.diff(cols["fl_ticks"]) < 0)  # the 16-bit counter wrapped
    assert sim.drive_toml["vehicle"]["ticks_per_rev"] == 96
    with pytest.raises(ParamError, match="gnss.bogus"):
        simulate("hills", overrides={"gnss.bogus": 1})
    with pytest.raises(ParamError, match="route.nonsense"):
        simulate("hills", overrides={"route.nonsense": 1})
    with pytest.raises(ParamError, match="gnss.rate_hz"):
        simulate("hills", overrides={"gnss.rate_hz": "fast"})


def _app() -> typer.Typer:
    app = typer.Typer()
    register(app)

    @app.callback()
    def _root() -> None:  # keep "simulate" a subcommand
        pass

    return app


def test_cli_list_and_errors(tmp_path):
    runner = CliRunner()
    res = runner.invoke(_app(), ["simulate", "--list"])
    assert res.exit_code == 0
    for name, description in list_scenarios().items():
        assert name in res.output and description.split(",")[0] in res.output
    res = runner.invoke(_app(), ["simulate", "hills", "-o", str(tmp_path / "x"), "--set", "imu.no_such_key=1"])
    assert res.exit_code == 2 and "imu.no_such_key" in res.output and "Traceback" not in res.output
    res = runner.invoke(_app(), ["simulate", "nowhere", "-o", str(tmp_path / "x")])
    assert res.exit_code == 2 and "nowhere" in res.output


def test_cli_writes_folder(tmp_path):
    res = CliRunner().invoke(_app(), ["simulate", "parking", "-o", str(tmp_path / "p"), "--seed", "3", "--set", "gnss.rate_hz=10"])
    assert res.exit_code == 0, res.output
    truth = json.loads((tmp_path / "p" / "truth_sensors.json").read_text())
    assert truth["seed"] == 3 and truth["gnss"]["rate_hz"] == 10.0

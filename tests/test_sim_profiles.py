"""Simulator GNSS and vehicle profiles, and the tunnel-2km / deep-urban presets (issue 11, point 8).

Each profile is checked, on seeded drives, against what its description
promises: rates, fix-type shares, error magnitudes against the truth, the
reported std against the real error, quantisation steps, a missing imu.csv,
offsets in truth_sensors.json. The defaults are checked byte for byte
against the simulator as it was before profiles existed.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from rtkdr.cli.simulate import register
from rtkdr.io.drive import load_drive
from rtkdr.sim import ParamError, simulate, write_drive
from rtkdr.sim.profiles import GNSS_PROFILES, VEHICLE_PROFILES, gnss_profile

# sha256 of the files written by simulate(name, seed) before profiles existed (commit d344b70).
GOLDEN_CSV = {
    ("parking", 11): {
        "gnss.csv": "5b20d86266376cc097a704f0c27663b0c1026133bf3a3070ed1531740df98176",
        "imu.csv": "4fbd30d0ef1ce0dea65881964a0acd6de05ce07519efcf86da26e98a5ae0c341",
        "lanes.geojson": "487351a6fa3ed0cf5142d9dcac21274143744c45fcc189df509a06bef077727d",
        "reference.csv": "7c0f48ccbbbe23a52f309544716a2ba6c94e5dfb03644e522e6207dfd9911eba",
        "segments.csv": "82bc17020686cfc8c8ab61e3e0079e04db3a5d319215228bd7f4764216aad356",
        "wheels.csv": "9d61623b22d4aba9fbf3d08bdf16cd6cc6ac9323457e005900888afabc4cdcf4",
        "yaw_rate.csv": "90b5612933e6bb1d3d57857e5c8faa3412c02a9d9e08a927c0b905afbe0dc35d",
    },
    ("urban-canyon", 0): {
        "gnss.csv": "b5ca9492e0aa8840808ed25541db0628df911a07ea46612e79ebda45f64c49be",
        "imu.csv": "8fa79ac9b950cb87fca93b74c2d9603ea1e87c685c8261f1b379b960bc6f344c",
        "lanes.geojson": "d54b885e85467a21e78501cdfd805e2673efbcde3401bcfa28786d6a0433ece2",
        "reference.csv": "2fbe6bc07360f95d08aaa2892f81398759c3aa9784647794b8157b330841545f",
        "segments.csv": "a59baa379266a6929863aeef93f83b551a7933369fade24535bbe5a0a371f727",
        "wheels.csv": "ac8a79b91af125ecaea570439cc839b6a89d5f055eaafc75aa03d6eb69d4f981",
        "yaw_rate.csv": "af112ea857f60734aadd18c2922433d22fe997ff5060752071786f0c8022d2f8",
    },
}
# sha256 of [truth_sensors.json, drive.toml] as canonical JSON, with the keys profiles added taken out
GOLDEN_LEGACY_META = {
    ("parking", 11): "b6d91f9f469c6045e48d46f63171be748ccfe22c6082cf9991209a5593d0a12c",
    ("urban-canyon", 0): "f21fe9a5ef9923a33db8b2c280c37b24617966217d4867385c6f4b424c1edc2f",
}
NEW_GNSS_PARAMS = ("solution", "dgps_std_m", "dgps_tau_s", "urban_error_factor", "side_bias_open_m", "side_bias_urban_m",
                   "side_bias_tau_s", "report_std_factor", "urban_report_std_factor", "std_from_hdop_m",
                   "multipath_open_rate_per_min", "sats_tau_s")
FIX_SINGLE, FIX_DGPS, FIX_FIXED, FIX_FLOAT = 1, 2, 4, 5


@lru_cache(maxsize=None)
def _sim(scenario: str, seed: int, gnss: str = "rtk-10hz", vehicle: str = "can-50hz"):
    return simulate(scenario, seed=seed, gnss_profile=gnss, vehicle_profile=vehicle)


def _labels(sim, label: str) -> list[tuple[float, float]]:
    seg = sim.tables["segments.csv"].columns
    return [(float(a), float(b)) for a, b, lab in zip(seg["t_start_s"], seg["t_end_s"], seg["label"], strict=True) if lab == label]


def _inside(t: np.ndarray, spans: list[tuple[float, float]]) -> np.ndarray:
    mask = np.zeros(len(t), dtype=bool)
    for a, b in spans:
        mask |= (t >= a) & (t < b)
    return mask


def _gnss_errors(sim) -> dict[str, np.ndarray]:
    """Per row of gnss.csv: horizontal error [m], its across-road part (left +) and along-road part, urban mask."""
    g = sim.tables["gnss.csv"].columns
    tr = sim.truth_at(g["t_s"] - sim.params.gnss.latency_s)
    east, north = sim.grid.to_grid(g["lat_deg"], g["lon_deg"])
    de, dn = east - tr.east_m, north - tr.north_m
    return {
        "h": np.hypot(de, dn),
        "cross": -np.sin(tr.yaw_rad) * de + np.cos(tr.yaw_rad) * dn,
        "along": np.cos(tr.yaw_rad) * de + np.sin(tr.yaw_rad) * dn,
        "urban": _inside(g["t_s"], _labels(sim, "urban")),
    }


def _rate_hz(t_s: np.ndarray) -> float:
    return 1.0 / float(np.median(np.diff(t_s)))


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _legacy_meta(folder: Path) -> str:
    """[truth_sensors.json, drive.toml] without what profiles added, as canonical JSON."""
    truth = json.loads((folder / "truth_sensors.json").read_text())
    toml = tomllib.loads((folder / "drive.toml").read_text())
    truth.pop("profiles")
    truth["imu"].pop("present")
    for key in ("solution", "has_std", "urban_error_factor", "side_bias_std_m", "side_bias_tau_s"):
        truth["gnss"].pop(key)
    truth["gnss"]["error_std_m"].pop("dgps")
    truth["gnss"]["error_tau_s"].pop("dgps")
    for key in NEW_GNSS_PARAMS:
        truth["params"]["gnss"].pop(key)
    truth["params"]["imu"].pop("present")
    toml["sim"].pop("gnss_profile")
    toml["sim"].pop("vehicle_profile")
    return hashlib.sha256(json.dumps([truth, toml], sort_keys=True).encode()).hexdigest()


# --------------------------------------------------------------------------- defaults: the simulator as it was
@pytest.mark.parametrize("scenario,seed", list(GOLDEN_CSV))
def test_default_profiles_byte_identical_to_before(tmp_path, scenario, seed):
    folder = write_drive(simulate(scenario, seed=seed, gnss_profile="rtk-10hz", vehicle_profile="can-50hz"), tmp_path / "d")
    assert {name: _sha(folder / name) for name in GOLDEN_CSV[scenario, seed]} == GOLDEN_CSV[scenario, seed]
    assert _legacy_meta(folder) == GOLDEN_LEGACY_META[scenario, seed]
    toml = tomllib.loads((folder / "drive.toml").read_text())
    truth = json.loads((folder / "truth_sensors.json").read_text())
    assert toml["sim"]["gnss_profile"] == "rtk-10hz" and toml["sim"]["vehicle_profile"] == "can-50hz"
    assert truth["profiles"]["gnss"]["name"] == "rtk-10hz" and truth["profiles"]["vehicle"]["sets"] == {}


def test_profile_records_and_unknown_names():
    for registry in (GNSS_PROFILES, VEHICLE_PROFILES):
        for name, prof in registry.items():
            assert prof.name == name and len(prof.description) > 40
    with pytest.raises(ParamError, match="unknown GNSS profile 'rtk-20hz'.*dgps-1hz.*single-5hz"):
        simulate("parking", gnss_profile="rtk-20hz")
    with pytest.raises(ParamError, match="unknown vehicle profile 'tesla'.*can-5hz-noimu.*big-offsets"):
        simulate("parking", vehicle_profile="tesla")
    with pytest.raises(ParamError, match="unknown GNSS profile 'dgps-1hz@fast'"):
        gnss_profile("dgps-1hz@fast")
    with pytest.raises(ParamError, match="gnss.solution"):
        simulate("parking", overrides={"gnss.solution": "ppp"})


# --------------------------------------------------------------------------- GNSS profiles
def test_rtk_5hz_float_mostly_float_with_submetre_std():
    sim = _sim("hills", 1, "rtk-5hz-float")
    g = sim.tables["gnss.csv"].columns
    err = _gnss_errors(sim)
    assert _rate_hz(g["t_s"]) == pytest.approx(5.0)
    fl = g["fix"] == FIX_FLOAT
    assert 0.6 <= fl.mean() <= 0.9, fl.mean()
    assert set(np.unique(g["fix"])) <= {FIX_FIXED, FIX_FLOAT, FIX_SINGLE}
    lo, hi = np.percentile(g["h_std_m"][fl], [5, 95])
    assert 0.2 <= lo and hi <= 1.0, (lo, hi)
    assert 0.15 <= np.median(err["h"][fl]) <= 0.8 and np.percentile(err["h"][fl], 99) < 2.0
    ratio = np.median(err["h"][fl] / g["h_std_m"][fl])
    assert 0.4 <= ratio <= 1.5, ratio  # a float std is roughly honest in open sky


def test_dgps_1hz_metre_errors_biased_sideways_gst_std():
    hills = _sim("hills", 1, "dgps-1hz")  # open sky only
    city = _sim("deep-urban", 1, "dgps-1hz")  # canyon
    go, gu = hills.tables["gnss.csv"].columns, city.tables["gnss.csv"].columns
    eo, eu = _gnss_errors(hills), _gnss_errors(city)
    urban = eu["urban"]
    assert _rate_hz(go["t_s"]) == pytest.approx(1.0) and _rate_hz(gu["t_s"]) == pytest.approx(1.0)
    assert np.mean(go["fix"] == FIX_DGPS) > 0.97  # SBAS/DGPS in open sky
    assert set(np.unique(gu["fix"])) == {FIX_SINGLE, FIX_DGPS}  # single spells in the canyon
    assert 0.8 <= np.median(eo["h"]) <= 3.0 and np.percentile(eo["h"], 95) <= 6.0
    assert 1.5 <= np.median(eu["h"][urban]) <= 6.0 and np.percentile(eu["h"][urban], 95) <= 20.0
    for g in (go, gu):
        lo, med = np.percentile(g["h_std_m"], [5, 50])
        assert 1.5 <= lo and 2.0 <= med <= 6.0, (lo, med)
    # sideways: the across-road error dominates and keeps its side for tens of seconds
    for e, m in ((eo, slice(None)), (eu, urban)):
        assert np.median(np.abs(e["cross"][m])) > 1.2 * np.median(np.abs(e["along"][m]))
    cross = eu["cross"][urban] - eu["cross"][urban].mean()
    lag = 20  # epochs = 20 s at 1 Hz (urban rows are nearly contiguous)
    assert np.corrcoef(cross[:-lag], cross[lag:])[0, 1] > 0.4
    # GST is fair in open sky and too small in the canyon
    ratio_open = np.median(eo["h"] / go["h_std_m"])
    ratio_urban = np.median(eu["h"][urban] / gu["h_std_m"][urban])
    assert ratio_open < 0.8 and ratio_urban > 1.3 * ratio_open, (ratio_open, ratio_urban)


def test_single_5hz_canyon_errors_and_hdop_std_that_underreports():
    sim = _sim("deep-urban", 1, "single-5hz")
    g = sim.tables["gnss.csv"].columns
    err = _gnss_errors(sim)
    assert _rate_hz(g["t_s"]) == pytest.approx(5.0)
    assert np.all(g["fix"] == FIX_SINGLE)
    urban = err["urban"]
    p10, p50, p95 = np.percentile(err["h"][urban], [10, 50, 95])
    assert p10 >= 3.0 and 5.0 <= p50 <= 50.0 and 20.0 <= p95 <= 60.0, (p10, p50, p95)
    assert np.median(err["h"][~urban]) <= 8.0
    np.testing.assert_allclose(g["h_std_m"], g["hdop"] * 2.0, rtol=0, atol=1e-9)
    assert np.mean(np.diff(g["num_sv"]) != 0) < 0.25  # changes over seconds (a per-epoch draw changes ~80 % of epochs)
    assert np.median(err["h"][urban] / g["h_std_m"][urban]) >= 3.0  # under-reports in the canyon


def test_lying_multipath_claims_fixed_with_small_std_in_every_burst():
    sim = _sim("deep-urban", 2, "lying-multipath")
    g = sim.tables["gnss.csv"].columns
    err = _gnss_errors(sim)
    bursts = sim.truth_sensors["gnss"]["multipath_bursts"]
    assert len(bursts) >= 15 and all(b["claims_fixed"] for b in bursts)
    assert all(3.0 <= b["peak_m"] <= 15.0 for b in bursts)
    plateau = _inside(g["t_s"], [(b["t_start_s"] + 3.0, b["t_end_s"] - 3.0) for b in bursts])
    assert plateau.sum() > 200
    assert np.all(g["fix"][plateau] == FIX_FIXED)
    assert np.all(g["h_std_m"][plateau] < 0.06)
    assert np.median(err["h"][plateau]) >= 3.0
    # and in open sky too (0.5 per minute): the highway has no urban zone at all
    hwy = _sim("open-highway", 0, "lying-multipath").truth_sensors["gnss"]["multipath_bursts"]
    assert 2 <= len(hwy) <= 12 and all(b["claims_fixed"] for b in hwy)


@pytest.mark.parametrize("profile,rate_hz,has_std", [("dgps-1hz@0.5hz", 0.5, True), ("single-5hz@2hz+nostd", 2.0, False),
                                                     ("rtk-10hz@10hz", 10.0, True), ("nmea-1hz", 1.0, False)])
def test_rate_and_nostd_modifiers(tmp_path, profile, rate_hz, has_std):
    short = {"route.parked_s": 10.0}  # the drive, not the parked minutes, is what matters here
    folder = write_drive(simulate("parking", seed=4, gnss_profile=profile, overrides=short), tmp_path / "d")
    drive = load_drive(folder)
    t = np.array([f.t_s for f in drive.gnss])
    assert _rate_hz(t) == pytest.approx(rate_hz)
    header = (folder / "gnss.csv").read_text().splitlines()[0].split(",")
    assert ("h_std_m" in header) is has_std and ("std_north_m" in header) is has_std
    toml = tomllib.loads((folder / "drive.toml").read_text())
    assert toml["gnss"] == {"has_std": has_std, "rate_hz": rate_hz}
    assert toml["sim"]["gnss_profile"] == profile
    assert gnss_profile(profile).has_std is has_std


def test_set_overrides_profile():
    sim = simulate("parking", seed=4, gnss_profile="dgps-1hz", overrides={"gnss.rate_hz": 2})
    assert _rate_hz(sim.tables["gnss.csv"].columns["t_s"]) == pytest.approx(2.0)


# --------------------------------------------------------------------------- vehicle profiles
def test_can_5hz_noimu(tmp_path):
    folder = write_drive(_sim("parking", 0, vehicle="can-5hz-noimu"), tmp_path / "d")
    assert not (folder / "imu.csv").exists()
    header = (folder / "wheels.csv").read_text().splitlines()[0]
    assert header == "t_s,speed_mps,reverse"
    drive = load_drive(folder)
    assert drive.imu == []
    t = np.array([w.t_s for w in drive.wheels])
    speed_kph = np.array([w.speed_mps for w in drive.wheels]) * 3.6
    yaw_dps = np.degrees([y.yaw_rate_rps for y in drive.yaw_rate])
    assert _rate_hz(t) == pytest.approx(5.0) and _rate_hz(np.array([y.t_s for y in drive.yaw_rate])) == pytest.approx(5.0)
    moving = speed_kph > 1.0
    assert moving.sum() > 500
    assert np.max(np.abs(speed_kph * 100 - np.round(speed_kph * 100))) < 1e-3  # 0.01 km/h steps
    assert np.max(np.abs(yaw_dps * 100 - np.round(yaw_dps * 100))) < 1e-6  # 0.01 deg/s steps
    truth = json.loads((folder / "truth_sensors.json").read_text())
    assert truth["imu"]["present"] is False and truth["wheels"]["form"] == "speed"


def test_ticks_100hz_wrapping_counters(tmp_path):
    sim = _sim("parking", 0, vehicle="ticks-100hz")
    folder = write_drive(sim, tmp_path / "d")
    w = sim.tables["wheels.csv"].columns
    assert _rate_hz(w["t_s"]) == pytest.approx(100.0)
    toml = tomllib.loads((folder / "drive.toml").read_text())
    assert toml["vehicle"]["ticks_wrap"] == 1024
    rl = w["rl_ticks"]
    assert rl.min() >= 0 and rl.max() < 1024
    steps = np.diff(rl)
    wraps = steps < 0
    assert wraps.sum() >= 20  # 1 km of driving, a wrap every ~22 m
    unwrapped = np.concatenate([[0], np.cumsum(np.where(wraps, steps + 1024, steps))])
    dist_m = unwrapped[-1] * sim.params.vehicle.wheel_circumference_m / sim.params.vehicle.ticks_per_rev
    ref = sim.tables["reference.csv"].columns
    ref_m = np.sum(np.abs(ref["speed_mps"])) / sim.params.reference_rate_hz
    scale = sim.truth_sensors["wheels"]["scale_factor"]["rl"]
    assert dist_m == pytest.approx(ref_m * scale, rel=0.02)
    drive = load_drive(folder)
    assert len(drive.wheels) == len(rl) and drive.imu


def test_big_offsets_in_truth_and_in_the_data():
    sim = _sim("hills", 3, vehicle="big-offsets")
    truth = sim.truth_sensors
    assert abs(truth["yaw_rate"]["offset_start_dps"]) == pytest.approx(1.5)
    assert abs(truth["imu"]["mount_pitch_deg"]) == pytest.approx(5.0)
    assert truth["wheels"]["scale_error_common"] == pytest.approx(0.04)
    lead = sim.params.start_unix_s + sim.params.lead_in_s - 0.5  # at rest, level, before moving off
    yaw = sim.tables["yaw_rate.csv"].columns
    at_rest = yaw["t_s"] < lead
    assert np.mean(yaw["yaw_rate_dps"][at_rest]) == pytest.approx(truth["yaw_rate"]["offset_start_dps"], abs=0.05)
    imu = sim.tables["imu.csv"].columns
    rest = imu["t_s"] < lead
    pitch = np.degrees(np.arctan2(np.mean(imu["acc_x_mps2"][rest]), np.mean(imu["acc_z_mps2"][rest])))
    assert pitch == pytest.approx(truth["imu"]["mount_pitch_deg"], abs=0.2)
    wheels = sim.tables["wheels.csv"].columns
    ref = sim.tables["reference.csv"].columns
    true_speed = np.interp(wheels["t_s"] - sim.params.wheels.latency_s, ref["t_s"], np.abs(ref["speed_mps"]))
    fast = true_speed > 10.0
    rear = 0.5 * (wheels["rl_mps"] + wheels["rr_mps"])
    assert np.median(rear[fast] / true_speed[fast]) == pytest.approx(1.04, abs=0.004)


# --------------------------------------------------------------------------- new presets
def _heading_change_deg(sim, a: float, b: float) -> float:
    ref = sim.tables["reference.csv"].columns
    m = (ref["t_s"] >= a) & (ref["t_s"] < b)
    h = np.unwrap(np.radians(ref["heading_deg"][m]))
    return math.degrees(h[-1] - h[0])


def test_tunnel_2km_preset():
    sim = _sim("tunnel-2km", 0)
    ref = sim.tables["reference.csv"].columns
    (a, b), = _labels(sim, "tunnel")
    m = (ref["t_s"] >= a) & (ref["t_s"] < b)
    length_m = np.sum(np.abs(ref["speed_mps"][m])) / sim.params.reference_rate_hz
    assert 2000.0 <= length_m <= 3000.0
    assert 40.0 <= 3.6 * np.mean(np.abs(ref["speed_mps"][m])) <= 60.0
    assert abs(_heading_change_deg(sim, a, b)) >= 30.0  # a curve inside
    (oa, ob), = _labels(sim, "outage")
    assert oa <= a and ob >= b
    g = sim.tables["gnss.csv"].columns
    near = _inside(g["t_s"], [(a - 30.0, a), (b, b + 30.0)])
    assert {FIX_FLOAT, FIX_SINGLE} <= set(np.unique(g["fix"][near]))
    bursts = _labels(sim, "multipath")
    assert any(x0 < a and x1 > a - 30.0 for x0, x1 in bursts) and any(x0 < b + 30.0 and x1 > b for x0, x1 in bursts)
    assert a - sim.params.start_unix_s >= 240.0  # ~4.5 min of good GNSS first


def test_deep_urban_preset():
    sim = _sim("deep-urban", 0)
    outages = _labels(sim, "outage")
    assert len(outages) == 2
    for a, b in outages:
        assert 35.0 <= b - a <= 45.0
        assert 70.0 <= abs(_heading_change_deg(sim, a, b)) <= 90.0
    assert len(_labels(sim, "standstill")) >= 15  # stop-and-go
    g = sim.tables["gnss.csv"].columns
    err = _gnss_errors(sim)
    lying = err["urban"] & (g["fix"] == FIX_FIXED) & (g["h_std_m"] < 0.06)
    assert np.mean(err["h"][lying] > 3.0) >= 0.3  # frequent bursts that claim RTK fixed
    assert len(sim.truth_sensors["gnss"]["multipath_bursts"]) >= 15


# --------------------------------------------------------------------------- CLI, reading, rtkdr run
def _sim_app() -> typer.Typer:
    app = typer.Typer()
    register(app)

    @app.command("noop")
    def _noop() -> None:  # a second command so typer keeps 'simulate' as a subcommand
        pass

    return app


def test_cli_profiles(tmp_path):
    runner = CliRunner()
    res = runner.invoke(_sim_app(), ["simulate", "--list"])
    assert res.exit_code == 0, res.output
    for name in [*GNSS_PROFILES, *VEHICLE_PROFILES, "tunnel-2km", "deep-urban"]:
        assert name in res.output
    res = runner.invoke(_sim_app(), ["simulate", "parking", "--gnss-profile", "dgps-1hz@0.5hz", "--vehicle-profile",
                                     "can-5hz-noimu", "--seed", "2", "-o", str(tmp_path / "p")])
    assert res.exit_code == 0, res.output
    toml = tomllib.loads((tmp_path / "p" / "drive.toml").read_text())
    assert toml["sim"] == {**toml["sim"], "gnss_profile": "dgps-1hz@0.5hz", "vehicle_profile": "can-5hz-noimu", "seed": 2}
    assert not (tmp_path / "p" / "imu.csv").exists()
    res = runner.invoke(_sim_app(), ["simulate", "parking", "--gnss-profile", "ublox", "-o", str(tmp_path / "q")])
    assert res.exit_code == 2 and "rtk-5hz-float" in res.output and "Traceback" not in res.output
    res = runner.invoke(_sim_app(), ["simulate", "parking", "--vehicle-profile", "ford", "-o", str(tmp_path / "q")])
    assert res.exit_code == 2 and "ticks-100hz" in res.output
    assert not (tmp_path / "q").exists()


@pytest.mark.parametrize("scenario,gnss,vehicle", [("deep-urban", "dgps-1hz", "can-5hz-noimu"),
                                                   ("tunnel-2km", "single-5hz", "can-5hz-noimu")])
def test_new_presets_load_and_run(tmp_path, scenario, gnss, vehicle):
    from rtkdr.cli.main import app

    folder = write_drive(_sim(scenario, 0, gnss, vehicle), tmp_path / scenario)
    drive = load_drive(folder)
    assert drive.gnss and drive.wheels and drive.yaw_rate and drive.reference is not None
    assert {rep.source: dict(rep.rejected) for rep in drive.reports if rep.rejected} == {}
    out = tmp_path / "track.csv"
    res = CliRunner().invoke(app, ["run", str(folder), "-o", str(out)])
    assert res.exit_code == 0, res.output
    rows = out.read_text().splitlines()
    assert len(rows) > 1000


def test_urban_report_std_factor_scales_only_urban_std():
    base = _sim("deep-urban", 1, "dgps-1hz")
    low = simulate("deep-urban", seed=1, gnss_profile="dgps-1hz", overrides={"gnss.urban_report_std_factor": 0.5})
    g0, g1 = base.tables["gnss.csv"].columns, low.tables["gnss.csv"].columns
    np.testing.assert_array_equal(g0["t_s"], g1["t_s"])
    np.testing.assert_array_equal(g0["lat_deg"], g1["lat_deg"])  # the errors are the same, only the claim changes
    urban = _gnss_errors(base)["urban"]
    np.testing.assert_allclose(g1["h_std_m"][urban], 0.5 * g0["h_std_m"][urban], rtol=1e-12)
    np.testing.assert_array_equal(g1["h_std_m"][~urban], g0["h_std_m"][~urban])

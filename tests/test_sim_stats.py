"""Injected noise and errors have the statistics their parameters say."""

from __future__ import annotations

import math

import numpy as np

from rtkdr.sim import NOISELESS, simulate
from rtkdr.sim.gnss import FIX_RTK_FIXED, FIX_RTK_FLOAT, FIX_SINGLE


def _in(t: np.ndarray, spans) -> np.ndarray:
    mask = np.zeros(len(t), dtype=bool)
    for a, b in spans:
        mask |= (t >= a) & (t < b)
    return mask


def test_yaw_rate_noise_std_and_offset():
    noise_dps = 0.08
    ov = dict(NOISELESS, **{"yaw.noise_dps": noise_dps, "yaw.offset_dps": 0.3, "yaw.rate_hz": 100.0})
    sim = simulate("open-highway", seed=5, overrides=ov)
    yr = sim.tables["yaw_rate.csv"].columns
    true_dps = np.degrees(sim.truth_at(yr["t_s"]).r_rps)
    resid = yr["yaw_rate_dps"] - true_dps - 0.3
    assert len(resid) > 50_000
    assert abs(resid.mean()) < 0.005
    assert abs(resid.std() / noise_dps - 1.0) < 0.10


def test_yaw_offset_random_walk_increments():
    rw = 0.01
    sim = simulate("open-highway", seed=2, overrides={"yaw.drift_rw_dps_per_sqrt_s": rw})
    y = sim.truth_sensors["yaw_rate"]
    knots = np.array(y["offset_knots_dps"])
    dt = np.diff(y["offset_knots_t_s"])
    assert np.allclose(dt, sim.params.yaw.drift_knot_s)
    assert abs(np.diff(knots).std() / (rw * math.sqrt(dt[0])) - 1.0) < 0.10
    assert 0.1 <= abs(y["offset_start_dps"]) <= 0.5  # drawn within the documented range


def test_wheel_scale_and_noise():
    ov = dict(NOISELESS, **{"wheels.scale_error": 0.018, "wheels.scale_spread": 0.002, "wheels.noise_mps": 0.03})
    sim = simulate("hills", seed=1, overrides=ov)
    wh = sim.tables["wheels.csv"].columns
    scales = sim.truth_sensors["wheels"]["scale_factor"]
    tr = sim.truth_at(wh["t_s"])
    rl_true = tr.speed_mps - tr.r_rps * 0.5 * sim.params.vehicle.track_width_m
    moving = rl_true > 5.0
    ratio = wh["rl_mps"][moving] / rl_true[moving]
    assert abs(np.median(ratio) - scales["rl"]) < 2e-4
    assert 1.01 < scales["rl"] < 1.03
    resid = wh["rl_mps"][moving] - rl_true[moving] * scales["rl"]
    assert abs(resid.std() / 0.03 - 1.0) < 0.10
    stopped = np.abs(tr.speed_mps) < 1e-9
    assert stopped.sum() > 100 and np.all(wh["rl_mps"][stopped] == 0.0)


def test_wheel_quantisation_is_toyota_like():
    sim = simulate("hills", seed=0)
    q = sim.params.wheels.quantum_mps
    v = sim.tables["wheels.csv"].columns["fl_mps"]
    assert abs(q * 3.6 - 0.01) < 1e-12
    assert np.allclose(v / q, np.round(v / q), atol=1e-6)


def test_mount_angle_at_rest_on_level():
    mount_deg = 2.3
    ov = dict(NOISELESS, **{"imu.mount_pitch_deg": mount_deg, "imu.acc_noise_mps2": 0.05})
    sim = simulate("parking", seed=0, overrides=ov)
    imu = sim.tables["imu.csv"].columns
    tr = sim.truth_at(imu["t_s"])
    rest = (np.abs(tr.speed_mps) < 1e-9) & (np.abs(tr.pitch_rad) < 1e-12)
    assert rest.sum() > 5000
    measured = math.degrees(math.atan2(imu["acc_x_mps2"][rest].mean(), imu["acc_z_mps2"][rest].mean()))
    assert abs(measured - mount_deg) < 0.01


def test_imu_at_rest_on_slope_reads_gravity_component():
    """DRIVE_FORMAT: at rest on an uphill theta, acc_x = g sin(theta) (mount 0)."""
    sim = simulate("hills", seed=0, overrides=NOISELESS)
    imu = sim.tables["imu.csv"].columns
    tr = sim.truth_at(imu["t_s"])
    rest_up = (np.abs(tr.speed_mps) < 1e-9) & (tr.pitch_rad > 0.05)
    assert rest_up.sum() > 500
    assert np.allclose(imu["acc_x_mps2"][rest_up], 9.80665 * np.sin(tr.pitch_rad[rest_up]), atol=1e-5)
    # pitch rate nose-up = -gyro_y: integrating -gyro_y follows the slope
    pitch = np.radians(np.cumsum(-imu["gyro_y_dps"]) / sim.params.imu.rate_hz)
    assert np.abs(pitch - tr.pitch_rad).max() < 2e-3


def test_gnss_error_std_per_fix_type():
    # short correlation times so that one drive holds many independent errors; no multipath
    ov = {"gnss.fixed_tau_s": 0.5, "gnss.float_tau_s": 0.5, "gnss.single_tau_s": 0.5, "gnss.multipath_rate_per_min": 0.0,
          "route.glass_tower_peak_m": 0.0, "gnss.rate_hz": 10.0}
    sim = simulate("urban-canyon", seed=4, overrides=ov)
    g = sim.tables["gnss.csv"].columns
    east, north = sim.grid.to_grid(g["lat_deg"], g["lon_deg"])
    tr = sim.truth_at(g["t_s"])
    gt = sim.params.gnss
    # epochs in reacquisition windows are fine too: the error model is the solution type's
    for fix, std in ((FIX_RTK_FIXED, gt.fixed_std_m), (FIX_RTK_FLOAT, gt.float_std_m), (FIX_SINGLE, gt.single_std_m)):
        sel = g["fix"] == fix
        assert sel.sum() > 150, f"fix {fix}: only {sel.sum()} epochs"
        err = np.concatenate([(east - tr.east_m)[sel], (north - tr.north_m)[sel]])
        assert abs(err.std() / std - 1.0) < 0.2, f"fix {fix}: std {err.std():.3f} m vs {std} m"
        assert np.median(g["h_std_m"][sel]) / (std * math.sqrt(2.0)) < 1.3


def test_multipath_fools_receiver_and_is_labelled():
    sim = simulate("urban-canyon", seed=0)
    g = sim.tables["gnss.csv"].columns
    seg = sim.tables["segments.csv"].columns
    spans = [(a, b) for a, b, lab in zip(seg["t_start_s"], seg["t_end_s"], seg["label"], strict=True) if lab == "multipath"]
    bursts = sim.truth_sensors["gnss"]["multipath_bursts"]
    # back-to-back bursts are one segment: spans are the exact union of the bursts
    starts, ends = {b["t_start_s"] for b in bursts}, {b["t_end_s"] for b in bursts}
    assert all(a in starts and b in ends for a, b in spans)
    assert all(any(a <= b["t_start_s"] and b["t_end_s"] <= z for a, z in spans) for b in bursts)
    east, north = sim.grid.to_grid(g["lat_deg"], g["lon_deg"])
    tr = sim.truth_at(g["t_s"])
    err = np.hypot(east - tr.east_m, north - tr.north_m)
    lied = (g["fix"] == FIX_RTK_FIXED) & (g["h_std_m"] < 0.1) & (err > 3.0)
    assert lied.sum() > 20  # claimed RTK fixed with a cm std, metres off
    assert np.all(_in(g["t_s"][lied], spans))


def test_urban_canyon_rtk_only_lateral_error_is_bad():
    """The paper's Pangyo drive: RTK-only lateral error mean > 2.5 m and max > 12 m."""
    for seed in (0, 1, 2):
        sim = simulate("urban-canyon", seed=seed)
        g = sim.tables["gnss.csv"].columns
        ok = g["fix"] > 0
        east, north = sim.grid.to_grid(g["lat_deg"][ok], g["lon_deg"][ok])
        tr = sim.truth_at(g["t_s"][ok])
        lateral = np.abs(-np.sin(tr.yaw_rad) * (east - tr.east_m) + np.cos(tr.yaw_rad) * (north - tr.north_m))
        assert lateral.mean() > 2.5 and lateral.max() > 12.0, (seed, lateral.mean(), lateral.max())


def test_tunnels_have_no_gnss_rows():
    sim = simulate("tunnel-1km", seed=0)
    g = sim.tables["gnss.csv"].columns
    seg = sim.tables["segments.csv"].columns
    tunnels = [(a, b) for a, b, lab in zip(seg["t_start_s"], seg["t_end_s"], seg["label"], strict=True) if lab == "tunnel"]
    outages = [(a, b) for a, b, lab in zip(seg["t_start_s"], seg["t_end_s"], seg["label"], strict=True) if lab == "outage"]
    assert len(tunnels) == 1 and 40.0 < tunnels[0][1] - tunnels[0][0] < 60.0  # 1 km at 80 km/h
    assert not np.any(_in(g["t_s"], outages))
    assert outages[0][0] == tunnels[0][0]
    # GNSS before the tunnel: at least 5 minutes of RTK fixed
    assert np.sum((g["t_s"] < tunnels[0][0]) & (g["fix"] == FIX_RTK_FIXED)) / sim.params.gnss.rate_hz > 290.0

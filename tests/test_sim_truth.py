"""Sensors integrate back to the truth: noiseless, and with the true errors removed.

Tolerance: 2 mm maximum position error over whole drives of 1-6 km. The
sensors run at 200 Hz here because the trapezoid/mid-heading integrator's
own error at 50 Hz is a few cm over an urban drive (it scales with dt^2);
at 200 Hz it is below 1 mm, so a 2 mm bound catches any real sensor bug
(a wrong sign, a missed cos(slope), a latency off by one sample...).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Geod

from rtkdr.sim import NOISELESS, simulate
from rtkdr.sim.integrate import dead_reckon

FAST_HZ = 200.0
TOL_M = 0.002


def _dr_error(sim, undo_errors: bool = False, apply_undo: bool = True) -> tuple[float, float]:
    """Max |DR - reference| [m] at the reference epochs, and the distance driven [m]."""
    wh, yr, ref = sim.tables["wheels.csv"].columns, sim.tables["yaw_rate.csv"].columns, sim.tables["reference.csv"].columns
    truth = sim.truth_sensors
    rl, rr = wh["rl_mps"], wh["rr_mps"]
    t_w = wh["t_s"] - truth["wheels"]["latency_s"] if apply_undo else wh["t_s"]
    t_y = yr["t_s"] - truth["yaw_rate"]["latency_s"] if apply_undo else yr["t_s"]
    yaw_dps = yr["yaw_rate_dps"]
    if undo_errors and apply_undo:
        rl = rl / truth["wheels"]["scale_factor"]["rl"]
        rr = rr / truth["wheels"]["scale_factor"]["rr"]
        yaw_dps = yaw_dps - np.interp(t_y, truth["yaw_rate"]["offset_knots_t_s"], truth["yaw_rate"]["offset_knots_dps"])
    speed = np.where(wh["reverse"] > 0, -1.0, 1.0) * 0.5 * (rl + rr)
    # common time base: the wheel instants (yaw rate has the same rate)
    yaw_rate = np.interp(t_w, t_y, np.radians(yaw_dps))
    slope = np.radians(np.interp(t_w, ref["t_s"], ref["slope_deg"]))
    e_ref, n_ref = sim.grid.to_grid(ref["lat_deg"], ref["lon_deg"])
    north_yaw = sim.grid.true_north_yaw_rad(ref["lat_deg"][:1], ref["lon_deg"][:1])[0]
    i0 = int(np.searchsorted(ref["t_s"], t_w[0] - 1e-9))
    yaw0 = north_yaw - math.radians(ref["heading_deg"][i0])
    # the sensor reads the body z rate; the heading turns faster by 1/cos(pitch)
    east, north, _ = dead_reckon(t_w, speed, yaw_rate / np.cos(slope), e_ref[i0], n_ref[i0], yaw0, slope)
    e_at, n_at = np.interp(ref["t_s"], t_w, east), np.interp(ref["t_s"], t_w, north)
    inside = (ref["t_s"] >= t_w[0]) & (ref["t_s"] <= t_w[-1])
    err = np.hypot(e_at - e_ref, n_at - n_ref)[inside]
    distance = float(np.sum(np.abs(np.diff(sim.truth_at(ref["t_s"]).sigma_m).clip(min=0))))
    return float(err.max()), distance


def _fast(extra: dict | None = None) -> dict:
    ov = dict(NOISELESS)
    ov.update({"wheels.rate_hz": FAST_HZ, "yaw.rate_hz": FAST_HZ, "imu.rate_hz": 50.0})
    ov.update(extra or {})
    return ov


@pytest.mark.parametrize("scenario", ["urban-canyon", "parking", "hills"])
def test_noiseless_sensors_integrate_to_truth(scenario):
    sim = simulate(scenario, seed=0, overrides=_fast())
    err, distance = _dr_error(sim)
    assert distance > 900.0
    assert err < TOL_M, f"{scenario}: DR off the reference by {err * 1000:.2f} mm over {distance:.0f} m"


ERRORS_ON = {
    "wheels.scale_error": 0.02,
    "wheels.scale_spread": 0.003,
    "wheels.latency_s": 0.03,
    "yaw.offset_dps": 0.4,
    "yaw.drift_rw_dps_per_sqrt_s": 0.01,
    "yaw.latency_s": 0.02,
}


def test_removing_true_errors_recovers_truth():
    sim = simulate("hills", seed=3, overrides=_fast(ERRORS_ON))
    err, _ = _dr_error(sim, undo_errors=True)
    assert err < TOL_M, f"errors removed, DR still off by {err * 1000:.2f} mm"
    # and the errors were really there: without removing them DR is far off
    raw_err, _ = _dr_error(sim, undo_errors=False, apply_undo=False)
    assert raw_err > 10.0


def test_reverse_and_standstill_truth():
    sim = simulate("parking", seed=0)
    ref = sim.tables["reference.csv"].columns
    rev = ref["reverse"] > 0
    assert rev.any()
    assert np.all(ref["speed_mps"][rev] <= 1e-12) and ref["speed_mps"][rev].min() < -0.5
    assert np.all(ref["speed_mps"][~rev] >= -1e-12)
    labels = sim.tables["segments.csv"].columns["label"]
    standstill = [(a, b) for a, b, lab in zip(sim.tables["segments.csv"].columns["t_start_s"],
                                              sim.tables["segments.csv"].columns["t_end_s"], labels, strict=True) if lab == "standstill"]
    assert max(b - a for a, b in standstill) >= 120.0  # the long parked standstill
    for a, b in standstill:
        inside = (ref["t_s"] > a) & (ref["t_s"] < b)
        assert np.all(np.abs(ref["speed_mps"][inside]) < 1e-9)


def test_heading_is_true_compass_of_motion():
    """Reference heading agrees with the direction of travel computed from lat/lon (true north, clockwise)."""
    sim = simulate("open-highway", seed=0, overrides=NOISELESS)
    ref = sim.tables["reference.csv"].columns
    moving = ref["speed_mps"] > 10.0
    # geodesic azimuth between consecutive samples on the WGS84 ellipsoid (independent of the sim's grid)
    azimuth, _, _ = Geod(ellps="WGS84").inv(ref["lon_deg"][:-1], ref["lat_deg"][:-1], ref["lon_deg"][1:], ref["lat_deg"][1:])
    bearing = np.asarray(azimuth) % 360.0
    mid_heading = np.degrees(np.angle(np.exp(1j * np.radians(ref["heading_deg"][1:])) + np.exp(1j * np.radians(ref["heading_deg"][:-1])))) % 360
    diff = (bearing - mid_heading + 180.0) % 360.0 - 180.0
    assert np.abs(diff[moving[1:] & moving[:-1]]).max() < 0.01


def test_slopes_are_real():
    """Reference height follows the road: dh/dt = speed * sin(slope); grades reach 8 % in hills."""
    sim = simulate("hills", seed=0, overrides=NOISELESS)
    ref = sim.tables["reference.csv"].columns
    grade = np.tan(np.radians(ref["slope_deg"]))
    assert 0.079 < np.abs(grade).max() <= 0.08 + 1e-9
    dh = np.diff(ref["height_m"]) / np.diff(ref["t_s"])
    mid = 0.5 * (ref["speed_mps"][1:] * np.sin(np.radians(ref["slope_deg"][1:])) + ref["speed_mps"][:-1] * np.sin(np.radians(ref["slope_deg"][:-1])))
    assert np.abs(dh - mid).max() < 2e-3

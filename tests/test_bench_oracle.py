"""The oracle drift of the robustness benchmark (rtkdr.bench.oracle): known answers for the pure dead reckoning
(noise-free straight road, a constant heading-rate residual, a scale residual, slope) and on simulated tunnels
(noise-free sensors of every wheel form give ~0; the default sensors a drift set by the gyro walk, below 1 % of 1 km)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtkdr.bench.oracle import oracle_drift_m, segment_oracle_drift_m
from rtkdr.sim import NOISELESS, simulate

DEG = math.pi / 180.0


def _straight(v_mps: float = 20.0, duration_s: float = 60.0, rate_hz: float = 50.0, yaw_rad: float = 0.3):
    t = np.arange(0.0, duration_s + 1e-9, 1.0 / rate_hz)
    return t, v_mps * t * math.cos(yaw_rad), v_mps * t * math.sin(yaw_rad), np.full(len(t), yaw_rad)


def test_noise_free_straight_tunnel_has_no_oracle_drift():
    t, e, n, yaw = _straight()
    scale, offset = 1.02, 0.3 * DEG
    d = oracle_drift_m(t, np.full(len(t), 20.0 * scale), np.full(len(t), offset), yaw_offset_rps=offset,
                       wheel_scale=scale, true_east_m=e, true_north_m=n, true_yaw_rad=yaw)
    assert d < 1e-9


def test_a_heading_rate_residual_gives_v_delta_t_squared_over_two():
    """The offset walked by delta after the entry: the lateral error grows as v delta T^2 / 2 (small angle)."""
    t, e, n, yaw = _straight(v_mps=20.0, duration_s=60.0)
    delta = 0.01 * DEG  # 20 m/s x 1.745e-4 rad/s x 3600 s^2 / 2 = 6.28 m
    d = oracle_drift_m(t, np.full(len(t), 20.0), np.full(len(t), 0.1 * DEG + delta), yaw_offset_rps=0.1 * DEG,
                       wheel_scale=1.0, true_east_m=e, true_north_m=n, true_yaw_rad=yaw)
    assert d == pytest.approx(20.0 * delta * 60.0 ** 2 / 2.0, rel=1e-3)


def test_a_scale_residual_and_the_slope():
    t, e, n, yaw = _straight(v_mps=10.0, duration_s=100.0)
    d = oracle_drift_m(t, np.full(len(t), 10.0 * 1.01), np.zeros(len(t)), yaw_offset_rps=0.0, wheel_scale=1.0,
                       true_east_m=e, true_north_m=n, true_yaw_rad=yaw)
    assert d == pytest.approx(0.01 * 10.0 * 100.0, rel=1e-9)  # 1 % of 1 km along the road
    slope = math.atan(0.04)  # 4 % down: the wheels roll 1/cos more than the plane advances
    rolled = 10.0 / math.cos(slope)
    d = oracle_drift_m(t, np.full(len(t), rolled), np.zeros(len(t)), yaw_offset_rps=0.0, wheel_scale=1.0,
                       true_east_m=e, true_north_m=n, true_yaw_rad=yaw, true_pitch_rad=np.full(len(t), -slope))
    assert d < 1e-9
    assert math.isnan(oracle_drift_m(t[:1], [1.0], [0.0], yaw_offset_rps=0.0, wheel_scale=1.0, true_east_m=e[:1],
                                     true_north_m=n[:1], true_yaw_rad=yaw[:1]))


def _tunnels(sim):
    seg = sim.tables["segments.csv"].columns
    return [(a, b) for a, b, label in zip(seg["t_start_s"], seg["t_end_s"], seg["label"], strict=True) if label == "tunnel"]


@pytest.mark.parametrize("vehicle", ["can-50hz", "can-5hz-noimu", "ticks-100hz"])
def test_noise_free_sensors_through_a_real_tunnel(vehicle):
    """tunnel-1km (a bend, 4 % down and up): noise-free sensors, no offset, no scale error: the oracle is ~0 for
    four wheel speeds, one vehicle speed at 5 Hz (trapezoid in the bend) and wrapping tick counters."""
    sim = simulate("tunnel-1km", seed=0, vehicle_profile=vehicle, overrides=NOISELESS)
    ((a, b),) = _tunnels(sim)
    # measured: 0.0 / 9 mm / 9.5 mm (the 5 Hz trapezoid in the bend; the ticks' 2 cm steps)
    assert segment_oracle_drift_m(sim, a, b) < (0.005 if vehicle == "can-50hz" else 0.03)


def test_the_default_sensors_leave_the_gyro_walk():
    """With the drawn offset (0.1-0.5 deg/s) and scale (+1-2.5 %) removed, what is left through 1 km is the walk and
    the noise: well above zero, below 1 % of the length."""
    sim = simulate("tunnel-1km", seed=0)
    ((a, b),) = _tunnels(sim)
    d = segment_oracle_drift_m(sim, a, b)
    assert 0.05 < d < 10.0  # 1 % of the ~1 km
    # the same drawn offset and scale, without the walk, the noise and the quantisation (without noise to dither
    # it, a 0.01 deg/s step is a bias of up to 0.005 deg/s: 0.4 m through this tunnel)
    still = simulate("tunnel-1km", seed=0, overrides={"yaw.drift_rw_dps_per_sqrt_s": 0.0, "yaw.noise_dps": 0.0,
                                                      "yaw.quantum_dps": 0.0, "wheels.noise_mps": 0.0,
                                                      "wheels.quantum_mps": 0.0, "wheels.scale_spread": 0.0})
    assert abs(still.truth_sensors["yaw_rate"]["offset_start_dps"]) >= 0.1  # the offset really is there
    assert segment_oracle_drift_m(still, a, b) < 0.1 * d  # what is left is the walk and the noise

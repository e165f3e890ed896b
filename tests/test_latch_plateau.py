"""The latch after a validation failure (docs/algorithm.md, ekf): a multipath plateau at a tunnel exit is not
believed, while a real drift out of a long tunnel is corrected at once; and neither state is one the filter
cannot leave."""

from __future__ import annotations

import math

import numpy as np
from synth import make_truth, run, sensor_samples

from rtkdr.core import Engine, GnssPosition, Params

TUNNEL = (200.0, 230.0)
PLATEAU = (230.5, 252.0)  # RTK fixed, 2 cm claimed, 10 m to the side after a 2 s ramp
PLATEAU_M = 10.0
RAMP_S = 2.0


def with_plateau(samples: list, t0: float, heading_rad: float) -> list:
    """Fixes inside PLATEAU moved PLATEAU_M to the left of the road (ramping in over RAMP_S): a wrong integer fix."""
    left = (-math.sin(heading_rad), math.cos(heading_rad))
    out = []
    for s in samples:
        rel = s.t_s - t0
        if isinstance(s, GnssPosition) and PLATEAU[0] <= rel <= PLATEAU[1]:
            k = min(1.0, (rel - PLATEAU[0]) / RAMP_S, (PLATEAU[1] - rel) / RAMP_S)
            s = s._replace(east_m=s.east_m + k * PLATEAU_M * left[0], north_m=s.north_m + k * PLATEAU_M * left[1])
        out.append(s)
    return out


def errors(truth, steps):
    t = np.array([s.t_s for s in steps])
    e = np.hypot(np.array([s.east_m for s in steps]) - np.interp(t, truth.t_s, truth.east_m),
                 np.array([s.north_m for s in steps]) - np.interp(t, truth.t_s, truth.north_m))
    return t - truth.t_s[0], e, np.array([s.h_std_m for s in steps])


def test_a_plateau_at_a_tunnel_exit_is_not_believed():
    truth = make_truth(320, lambda t: 14.0, lambda t: 0.0, rate_hz=50.0)
    samples = sensor_samples(truth, yaw_offset_rps=math.radians(0.2), yaw_noise_rps=math.radians(0.03), gnss_rate_hz=5.0,
                             gnss_noise_m=0.01, gnss_std_m=0.02, gnss_gaps=(TUNNEL,), seed=3)
    steps = run(Engine(Params()), with_plateau(samples, truth.t_s[0], float(truth.yaw_rad[0])))
    t, err, h_std = errors(truth, steps)
    on_plateau = (t > PLATEAU[0] + RAMP_S) & (t < PLATEAU[1])
    assert err[on_plateau].max() < 0.4 * PLATEAU_M  # DR holds; the plateau is latched out
    after = t > PLATEAU[1] + 30.0
    assert err[after].max() < 0.3  # and the clean fixes after it are taken again: no state it cannot leave
    moving = t > 30.0
    assert np.mean(err[moving] <= 3.0 * h_std[moving]) >= 0.95


def test_a_real_drift_out_of_a_long_tunnel_is_corrected_at_once():
    """A 0.05 deg/s offset never learned (drift learning off), 2 minutes underground at 16 m/s: 100 m at the exit."""
    truth = make_truth(330, lambda t: 16.0, lambda t: 0.0, rate_hz=50.0)
    gap = (150.0, 270.0)
    samples = sensor_samples(truth, yaw_offset_rps=math.radians(0.05), gnss_rate_hz=5.0, gnss_noise_m=0.01,
                             gnss_std_m=0.02, gnss_gaps=(gap,), seed=4)
    params = Params().with_overrides({"drift.enabled": False, "error.heading_drift_dps": 0.05})
    steps = run(Engine(params), samples)
    t, err, _ = errors(truth, steps)
    at_exit = err[(t > gap[1] - 1.0) & (t < gap[1])].max()
    assert at_exit > 90.0  # the drift is real and large (no plateau: beyond ekf.latch_max_multipath_m) ...
    assert err[(t > gap[1] + 15.0) & (t < gap[1] + 30.0)].max() < 0.5  # ... and GNSS is believed within 15 s

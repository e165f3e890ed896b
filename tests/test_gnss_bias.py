"""The Kalman fusion's GNSS bias states (docs/algorithm.md "Fusion"): known answers, seeded simulations, invariants.

A receiver without RTK errs to one side for tens of seconds. The filter carries that error as a Gauss-Markov bias
(``ekf.corr_share`` of a fix's variance, time constant ``ekf.corr_time_*``), so DR smooths the fixes instead of
following them, and a gap in the fixes is not mistaken for a run of refused ones.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from synth import make_truth, run, sensor_samples

from rtkdr.core import Engine, Params, ekf
from rtkdr.core.ekf_fusion import CONFIDENCE_RESET
from rtkdr.core.types import Fix, GnssPosition

DEG = math.pi / 180.0


# ---------------------------------------------------------------- known answers
def test_bias_heading_variance_known_answer():
    # 1 m^2 per axis, tau 30 s, a 10 s fit over 100 m: 2 (1 - e^(-1/3)) / 100^2
    assert ekf.bias_heading_variance(1.0, 30.0, 10.0, 100.0) == pytest.approx(2.0 * (1.0 - math.exp(-1.0 / 3.0)) / 1e4)
    # no bias, no time constant (RTK fixed), no span: nothing
    assert ekf.bias_heading_variance(0.0, 30.0, 10.0, 100.0) == 0.0
    assert ekf.bias_heading_variance(1.0, 0.0, 10.0, 100.0) == 0.0
    assert ekf.bias_heading_variance(1.0, 30.0, 10.0, math.nan) == 0.0
    # a fit much longer than tau sees two independent biases: 2 var / span^2
    assert ekf.bias_heading_variance(4.0, 1.0, 1e3, 200.0) == pytest.approx(8.0 / 200.0 ** 2)


def test_predict_decays_the_bias_and_adds_its_process_noise():
    """A step with decay phi: the bias variance becomes phi^2 P + q, its correlations with the rest phi x."""
    p = ekf.diagonal((1.0, 1.0, 1e-4, 1e-6, 1e-4, 1e-4, 4.0, 4.0))
    p[ekf.E][ekf.BIAS_E] = p[ekf.BIAS_E][ekf.E] = 2.0
    phi = math.exp(-0.1 / 30.0)
    q = 4.0 * (1.0 - phi * phi)
    ekf.predict(p, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, phi, q)
    assert p[ekf.BIAS_E][ekf.BIAS_E] == pytest.approx(phi * phi * 4.0 + q) == pytest.approx(4.0)
    assert p[ekf.E][ekf.BIAS_E] == pytest.approx(2.0 * phi) and p[ekf.BIAS_E][ekf.E] == p[ekf.E][ekf.BIAS_E]
    assert p[ekf.E][ekf.E] == pytest.approx(1.0)


# ---------------------------------------------------------------- seeded simulations
def _sideways_biased(samples: list, truth, sigma_m: float, tau_s: float, white_m: float, seed: int) -> list:
    """The fixes of ``samples`` with a Gauss-Markov error across the road (sigma_m, tau_s) plus white noise."""
    rng = np.random.default_rng(seed)
    out, b, t_prev = [], 0.0, None
    for s in samples:
        if not isinstance(s, GnssPosition):
            out.append(s)
            continue
        if t_prev is None:
            b = sigma_m * rng.standard_normal()
        else:
            phi = math.exp(-(s.t_s - t_prev) / tau_s)
            b = phi * b + sigma_m * math.sqrt(1.0 - phi * phi) * rng.standard_normal()
        t_prev = s.t_s
        yaw = float(np.interp(s.t_s, truth.t_s, truth.yaw_rad))
        we, wn = white_m * rng.standard_normal(2)
        out.append(s._replace(east_m=s.east_m - math.sin(yaw) * b + we, north_m=s.north_m + math.cos(yaw) * b + wn))
    return out


def _lateral_m(t_s, east_m, north_m, truth) -> np.ndarray:
    yaw = np.interp(t_s, truth.t_s, truth.yaw_rad)
    de = np.asarray(east_m) - np.interp(t_s, truth.t_s, truth.east_m)
    dn = np.asarray(north_m) - np.interp(t_s, truth.t_s, truth.north_m)
    return np.abs(-np.sin(yaw) * de + np.cos(yaw) * dn)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_dr_smooths_fixes_that_err_to_one_side(seed):
    """1 Hz DGPS fixes 1.5 m to one side (tau 40 s) plus 0.5 m white, 10 min at 25 m/s on a gently winding road,
    a 0.2 deg/s offset learned cold: the fused lateral error is below the fixes' own (measured 0.88-0.92 x; 0.92-1.01 x before the bias states)."""
    truth = make_truth(600.0, lambda t: 25.0, lambda t: 0.02 * math.sin(t / 30.0))
    clean = sensor_samples(truth, yaw_offset_rps=0.2 * DEG, yaw_noise_rps=0.02 * DEG, gnss_rate_hz=1.0,
                           gnss_fix=Fix.DGNSS, gnss_std_m=2.0, seed=seed)
    samples = _sideways_biased(clean, truth, 1.5, 40.0, 0.5, seed)
    t_from = truth.t_s[0] + 60.0
    fixes = [s for s in samples if isinstance(s, GnssPosition) and s.t_s > t_from]
    gnss = _lateral_m([f.t_s for f in fixes], [f.east_m for f in fixes], [f.north_m for f in fixes], truth).mean()
    steps = [o for o in run(Engine(Params()), samples) if o.t_s > t_from]
    fused = _lateral_m([o.t_s for o in steps], [o.east_m for o in steps], [o.north_m for o in steps], truth).mean()
    assert fused < 0.97 * gnss, f"fused {fused:.3f} m vs fixes {gnss:.3f} m"


def test_a_gap_in_the_fixes_is_not_a_run_of_refused_fixes():
    """Invariant (the way back must not destroy a good calibration): the fixes just before a 150 s tunnel are
    refused (a 20 m multipath jump) and so are the first ones after it (validation needs a new base). Time
    without fixes is not time with refused ones: no confidence reset, and the offset learned before stays.
    (Before, the first refused fix after the tunnel found a refused run 'older than ekf.reset_s' and reset the
    offset to its 1 deg/s cold prior.)"""
    truth = make_truth(330.0, lambda t: 15.0, lambda t: 0.02 * math.sin(t / 25.0))
    offset = 0.3 * DEG
    samples = sensor_samples(truth, yaw_offset_rps=offset, yaw_noise_rps=0.02 * DEG, gnss_rate_hz=5.0, gnss_noise_m=0.02,
                             gnss_gaps=((150.0, 300.0),), seed=4)
    t0 = truth.t_s[0]
    jumped = [s._replace(north_m=s.north_m + 20.0) if isinstance(s, GnssPosition) and 147.0 <= s.t_s - t0 <= 150.0 else s
              for s in samples]
    eng = Engine(Params())
    steps = run(eng, jumped)
    assert eng.fusion.rejections[CONFIDENCE_RESET] == 0
    after = [o for o in steps if 300.0 < o.t_s - t0 < 310.0]
    assert after and max(abs(o.yaw_offset_rps - offset) for o in after) < 0.02 * DEG
    assert steps[-1].h_std_m < 0.5  # and GNSS is back in use by the end

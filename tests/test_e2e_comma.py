"""End to end on the bundled real drive (comma2k19 RAV4, 60 s of I-280)."""

import math

import numpy as np
import pytest

from rtkdr.eval import evaluate_drive, rtk_only_track
from rtkdr.faults import mid_gnss_outage
from rtkdr.replay import run_drive

OUTAGE_S = 30.0
# The bound reached with 30 s (about 510 m) of GNSS removed after only ~15 s of calibration: 4.4 m
# (0.9 % of the distance). Asserted with margin: 10 m (2 %).
OUTAGE_MAX_ERROR_M = 10.0


@pytest.fixture(scope="module")
def normal(comma_drive):
    result = run_drive(comma_drive)
    return result, evaluate_drive(result.track, comma_drive)


@pytest.fixture(scope="module")
def outage(comma_drive):
    d = mid_gnss_outage(comma_drive, OUTAGE_S)
    result = run_drive(d)
    return d, result, evaluate_drive(result.track, d)


def test_fused_follows_reference_as_closely_as_gnss(normal):
    result, ev = normal
    assert ev.fused.coverage > 0.98
    # where GNSS is good the fused track is no worse than the GNSS itself (lateral, the paper's metric)
    assert ev.fused.lateral.rms_m <= ev.rtk_only.lateral.rms_m * 1.02
    assert ev.fused.lateral.mean_m <= ev.rtk_only.lateral.mean_m
    # the filter smooths the fixes: through the braking (25-45 s) it trails their lateral wander by ~0.1 m
    # (0.61 against 0.54 m; the paper blend, which follows each fix, 0.55)
    assert ev.fused.lateral.max_m <= ev.rtk_only.lateral.max_m * 1.2
    assert ev.fused.horizontal.rms_m <= ev.rtk_only.horizontal.rms_m * 1.02
    # and it is smooth: no output jump beyond the distance driven plus the blending limit (2 m/s x 12 ms)
    assert ev.fused.max_step_excess_m < 0.3


def test_learns_the_real_sensor_errors(normal):
    result, _ = normal
    cal = result.calibration_end
    # README of the drive: CAN yaw rate minus reference yaw rate = -0.408 deg/s; rear wheels / reference speed = 0.991
    assert math.degrees(cal.yaw_offset_rps) == pytest.approx(-0.408, abs=0.06)
    assert cal.wheel_scale == pytest.approx(1 / 0.991, abs=0.004)


def test_outage_keeps_a_position_with_bounded_error(outage):
    d, result, ev = outage
    (drift,) = ev.fused.drift
    assert drift.coverage == 1.0  # a position at every reference epoch of the outage
    assert drift.length_m > 450
    assert drift.max_error_m < OUTAGE_MAX_ERROR_M
    assert ev.rtk_only.drift[0].coverage == 0.0
    modes = result.track.mode
    t = result.track.t_s
    inside = (t > d.segments[-1].t_start_s + 1.5) & (t < d.segments[-1].t_end_s)
    assert set(modes[inside]) == {"dr"}


def test_error_estimate_grows_through_the_outage_and_stays_honest(outage):
    d, result, ev = outage
    seg = d.segments[-1]
    t = result.track.t_s
    inside = (t > seg.t_start_s + 1.5) & (t < seg.t_end_s)
    h = result.track.h_std_m[inside]
    assert np.all(np.diff(h) >= 0.0)
    assert ev.fused.within_3sigma > 0.95


def test_baseline_is_the_drives_own_fixes(comma_drive):
    base = rtk_only_track(comma_drive)
    assert len(base) == 579

"""A CAN gap (wheels and yaw rate silent 5 s, then back; issue 28 "CAN silent for 5 s"): nothing is learned
across it. The first step after it spans the silence on a guessed turning, so the engine clears the epochs
before it (no validation base or heading fit across it) and the Kalman filter grows heading and position and
decouples its calibration (rtkdr.core.ekf_fusion.EkfFusion.bridged_gap). Before: the track ran 2.3 m off for
5 s and 1.2 m 15 s later on the bundled drive; live, with a calibration file, the offset moved 0.34 deg/s."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rtkdr.core.types import Calibration
from rtkdr.replay import params_for_drive, run_drive

GAP_AT_S, GAP_S = 30.0, 5.0


def _cut(drive):
    t0 = drive.wheels[0].t_s
    a, b = t0 + GAP_AT_S, t0 + GAP_AT_S + GAP_S
    cut = lambda xs: [x for x in xs if not (a <= x.t_s < b)]  # noqa: E731
    return dataclasses.replace(drive, wheels=cut(drive.wheels), yaw_rate=cut(drive.yaw_rate), imu=cut(drive.imu)), b


@pytest.mark.parametrize("calibrated", [False, True])
def test_a_can_gap_damages_neither_the_track_nor_the_calibration(comma_drive, calibrated):
    p = params_for_drive(comma_drive)
    cal = Calibration(yaw_offset_rps=math.radians(-0.40), wheel_scale=1.0, learned=True) if calibrated else None
    clean = run_drive(comma_drive, p, cal)
    gapped, t_resume = _cut(comma_drive)
    got = run_drive(gapped, p, cal)
    assert any("gap bridged" in k for k in got.engine_rejections)
    for after_s, bound_m in ((5.0, 0.5), (15.0, 0.8)):  # before: 2.34 m and 1.17 m
        i = np.searchsorted(clean.track.t_s, t_resume + after_s)
        j = np.searchsorted(got.track.t_s, clean.track.t_s[i])
        err = math.hypot(clean.track.east_m[i] - got.track.east_m[j], clean.track.north_m[i] - got.track.north_m[j])
        assert err < bound_m, f"{err:.2f} m off the uninterrupted track {after_s:g} s after the gap"
    d_offset = math.degrees(got.calibration_end.yaw_offset_rps - clean.calibration_end.yaw_offset_rps)
    assert abs(d_offset) < 0.02
    assert abs(got.calibration_end.wheel_scale - clean.calibration_end.wheel_scale) < 0.005  # 5 s fewer to learn from

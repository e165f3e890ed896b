"""Issue 'Beyond the paper': wheel scale, standstill, reverse, latency, lever arm, persistence, status."""

import json
import math

import numpy as np
import pytest
from synth import make_truth, run, sensor_samples

from rtkdr.core import Calibration, Engine, Params
from rtkdr.core.angles import wrap_pi
from rtkdr.core.types import Mode, Status
from rtkdr.io.calib import CalibrationFileError, load_calibration, save_calibration

DEG = math.pi / 180.0


def err_m(steps, truth, t_from=None):
    """Horizontal error of each valid output against the truth at its time [m]."""
    t = np.array([s.t_s for s in steps])
    e = np.array([s.east_m for s in steps])
    n = np.array([s.north_m for s in steps])
    ok = np.isfinite(e) & ((t >= t_from) if t_from is not None else True)
    te = np.interp(t[ok], truth.t_s, truth.east_m)
    tn = np.interp(t[ok], truth.t_s, truth.north_m)
    return np.hypot(e[ok] - te, n[ok] - tn)


def test_wheel_scale_on_a_winding_road():
    """2.5 % too-high CAN speed on gentle curves: within 0.2 % after 5 minutes."""
    truth = make_truth(300.0, lambda t: 18.0, lambda t: 0.04 * math.sin(t / 30.0))
    eng = Engine(Params())
    run(eng, sensor_samples(truth, wheel_scale=1.025, gnss_noise_m=0.01, seed=11))
    assert eng.calibration().wheel_scale * 1.025 == pytest.approx(1.0, abs=0.002)


def test_standstill_ten_minutes_no_drift_and_offset_learned_at_rest():
    offset = 0.3 * DEG
    stop0, stop1 = 30.0, 630.0
    truth = make_truth(660.0, lambda t: 0.0 if stop0 <= t <= stop1 else 10.0, lambda t: 0.0)
    samples = sensor_samples(truth, yaw_offset_rps=offset, yaw_noise_rps=0.05 * DEG, gnss_noise_m=0.02, seed=12)
    steps = run(Engine(Params()), samples)
    t0 = truth.t_s[0]
    still = [s for s in steps if t0 + stop0 + 1.0 < s.t_s < t0 + stop1]
    assert all(s.standstill for s in still)
    e = np.array([s.east_m for s in still])
    n = np.array([s.north_m for s in still])
    yaw = np.array([s.yaw_rad for s in still])
    assert np.ptp(e) < 0.01 and np.ptp(n) < 0.01  # position held (< 1 cm over 10 minutes)
    assert np.ptp(yaw) < 0.01 * DEG  # heading held
    assert abs(still[-1].yaw_offset_rps - offset) < 0.005 * DEG  # the offset seen directly at rest
    assert {s.gnss_reject_reason for s in still[100:]} == {"standstill: position held"}


@pytest.mark.parametrize("flag", [False, True], ids=["signed speed", "reverse flag"])
def test_reverse_does_not_turn_the_heading(flag):
    """Forward 40 s, then 25 s backwards at 3 m/s with a gentle turn: heading stays the nose direction."""
    truth = make_truth(70.0, lambda t: 10.0 if t < 40 else (0.0 if t < 45 else -3.0), lambda t: 0.0 if t < 45 else 0.02)
    # RTK fixed, 1 cm: at 3 m/s the 5-point heading is then precise enough (sqrt(2) x 1 cm / 1.2 m = 0.7 deg)
    steps = run(Engine(Params()), sensor_samples(truth, gnss_noise_m=0.01, gnss_std_m=0.01, reverse_flag=flag, seed=13))
    back = [s for s in steps if s.t_s > truth.t_s[0] + 47]
    assert all(s.reverse for s in back)
    yaw_true = np.interp([s.t_s for s in back], truth.t_s, truth.yaw_rad)
    yaw_err = np.array([wrap_pi(s.yaw_rad - y) for s, y in zip(back, yaw_true)])
    assert np.abs(yaw_err).max() < 1.0 * DEG
    assert err_m(back, truth).max() < 0.1


def test_latency_configured_and_estimated():
    """Fixes stamped 0.15 s late, speed going up and down: not estimated, the output trails; configured, the error
    vanishes; estimated (the default filter, and the paper fusion's binary controller), it is found."""
    truth = make_truth(300.0, lambda t: 15.0 + 5.0 * math.sin(t / 8.0), lambda t: 0.0)
    samples = sensor_samples(truth, gnss_latency_s=0.15, seed=14)
    late = err_m(run(Engine(Params().with_overrides({"latency.enabled": False})), samples), truth, truth.t_s[0] + 100)
    assert np.median(late) > 1.0  # 0.15 s at ~15 m/s: the output trails by ~2 m
    configured = err_m(run(Engine(Params().with_overrides({"gnss.latency_s": 0.15, "latency.enabled": False})), samples),
                       truth, truth.t_s[0] + 100)
    assert np.median(configured) < 0.05
    for overrides in ({}, {"fusion.method": "paper", "latency.paper_controller": True}):
        eng = Engine(Params().with_overrides(overrides))
        estimated = err_m(run(eng, samples), truth, truth.t_s[0] + 200)
        # known bias of the filter's clock regression here (docs/algorithm.md): the slope filter's response to the
        # acceleration reads as 0.03 s of latency (without the IMU it is exact): it settles 0.03 s high, 0.4 m at 15 m/s
        assert eng.calibration().gnss_latency_s == pytest.approx(0.15, abs=0.02 if overrides else 0.035), overrides
        assert np.median(estimated) < (0.3 if overrides else 0.5), overrides


def test_lever_arm_applied_before_blending():
    truth = make_truth(120.0, lambda t: 10.0, lambda t: 0.1)  # a 100 m radius circle
    samples = sensor_samples(truth, antenna_xy_m=(1.5, 0.4), seed=15)
    without = err_m(run(Engine(Params()), samples), truth, truth.t_s[0] + 30)
    with_arm = err_m(run(Engine(Params().with_overrides({"gnss.lever_arm_x_m": 1.5, "gnss.lever_arm_y_m": 0.4})), samples), truth, truth.t_s[0] + 30)
    assert np.median(without) == pytest.approx(math.hypot(1.5, 0.4), abs=0.1)
    assert np.median(with_arm) < 0.03


@pytest.mark.parametrize("fusion,gnss_s,ratio", [("paper", 20.0, 0.3), ("ekf", 10.0, 0.6)])
def test_calibration_persists_and_second_drive_starts_calibrated(tmp_path, fusion, gnss_s, ratio):
    """Drive one learns a 0.4 deg/s offset and a 2 % scale; saved and loaded, drive two (GNSS for gnss_s, then an
    outage to 60 s) drifts far less than starting cold. The filter learns so much in 10 s cold (0.31 m at the end
    of the 50 s outage, the paper fusion 60 m) that its warm start gains less: 0.15 m."""
    params = Params().with_overrides({"fusion.method": fusion})
    offset = 0.4 * DEG
    truth1 = make_truth(300.0, lambda t: 15.0, lambda t: 0.03 * math.sin(t / 20.0))
    eng1 = Engine(params)
    run(eng1, sensor_samples(truth1, yaw_offset_rps=offset, wheel_scale=1.02, yaw_noise_rps=0.03 * DEG, gnss_noise_m=0.01, seed=16))
    path = tmp_path / "calib.json"
    save_calibration(eng1.calibration(), path, vehicle="test car", drive="one")
    loaded = load_calibration(path)
    assert loaded.learned
    assert loaded.yaw_offset_rps == pytest.approx(eng1.calibration().yaw_offset_rps, abs=1e-12)
    truth2 = make_truth(60.0, lambda t: 15.0, lambda t: 0.0)
    s2 = sensor_samples(truth2, yaw_offset_rps=offset, wheel_scale=1.02, gnss_gaps=((gnss_s, 60.0),), seed=17)
    cold = err_m(run(Engine(params), s2), truth2).max()
    warm_engine = Engine(params, loaded)
    warm = err_m(run(warm_engine, s2), truth2).max()
    assert warm < ratio * cold and warm < 3.0
    assert abs(warm_engine.calibration().yaw_offset_rps - offset) < 0.03 * DEG  # fine steps / a small prior kept it
    if fusion == "ekf":
        assert cold < 1.0


@pytest.mark.parametrize(
    "body,message",
    [
        ("not json", "not JSON"),
        (json.dumps({"format": "other-tool", "version": 1}), "not an rtkdr calibration file"),
        (json.dumps([1, 2]), "not an rtkdr calibration file"),
        (json.dumps({"format": "rtkdr-calibration", "version": 2}), "version 2 is not supported"),
        (json.dumps({"format": "rtkdr-calibration", "version": 1, "yaw_offset_dps": 0.1}), "field 'mount_pitch_deg'"),
        (json.dumps({"format": "rtkdr-calibration", "version": 1, "yaw_offset_dps": 0.1, "mount_pitch_deg": 1, "wheel_scale": 7, "gnss_latency_s": 0}), "'wheel_scale' = 7"),
    ],
)
def test_bad_or_foreign_calibration_refused(tmp_path, body, message):
    path = tmp_path / "c.json"
    path.write_text(body)
    with pytest.raises(CalibrationFileError, match=message) as exc:
        load_calibration(path)
    assert str(path) in str(exc.value)


def test_fusion_status_through_a_drive():
    truth = make_truth(400.0, lambda t: 0.0 if t < 5 else 15.0, lambda t: 0.03 * math.sin(t / 15.0))
    samples = sensor_samples(truth, yaw_offset_rps=0.2 * DEG, yaw_noise_rps=0.03 * DEG, gnss_noise_m=0.01, gnss_gaps=((350.0, 380.0),), seed=18)
    steps = run(Engine(Params()), samples)
    statuses = [s.status for s in steps]
    first = {st: statuses.index(st) for st in set(statuses)}
    assert first[Status.INITIALISING] < first[Status.CALIBRATING] < first[Status.FUSED] < first[Status.DR_ONLY]
    t0 = truth.t_s[0]
    in_outage = [s for s in steps if t0 + 352 < s.t_s < t0 + 380]
    assert all(s.status == Status.DR_ONLY and s.mode == Mode.DR for s in in_outage)
    assert steps[-1].status == Status.FUSED


def test_rejected_gnss_says_why():
    from rtkdr.core.types import GnssPosition

    truth = make_truth(40.0, lambda t: 15.0, lambda t: 0.0)
    samples = sensor_samples(truth, seed=19)
    samples = [s._replace(fix=1, h_std_m=3.0) if isinstance(s, GnssPosition) and s.t_s > truth.t_s[0] + 30 else s for s in samples]
    # the paper fusion's 3.5.2 std rule; isolate it: keep the noisy receiver's headings (their own noise check would
    # otherwise stop trust)
    eng = Engine(Params().with_overrides({"fusion.method": "paper", "validation.max_heading_noise_deg": 90.0}))
    steps = run(eng, samples)
    assert steps[-1].gnss_reject_reason == "receiver std above DR error"
    assert eng.rejections["receiver std above DR error"] > 50
    assert Calibration().learned is False
    # with the noise check on, such a receiver gives no headings and trust lapses: said so too
    eng2 = Engine(Params().with_overrides({"fusion.method": "paper"}))
    steps2 = run(eng2, samples)
    assert steps2[-1].gnss_reject_reason == "validation: interval DR disagrees"
    # the filter weights such fixes instead of refusing them: applied ("" reason), the output stays on the road
    eng3 = Engine(Params())
    steps3 = run(eng3, samples)
    assert steps3[-1].gnss_reject_reason == ""
    assert err_m(steps3, truth, truth.t_s[0] + 30).max() < 0.5

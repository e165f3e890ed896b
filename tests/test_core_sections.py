"""Known answers, section by section of ALGORITHM.md (tolerances stated per test)."""

import math

import numpy as np
import pytest
from synth import G_MPS2, make_truth, run, sensor_samples

from rtkdr.core import Engine, Params
from rtkdr.core.angles import compass_deg_from_yaw, wrap_pi, yaw_from_compass_deg
from rtkdr.core.calibration import BinaryIController
from rtkdr.core.dr import YawRateIntegral, compose, dr_step, relative_increment, replay_increments
from rtkdr.core.fusion import correction_speed_mps, correction_step, grow_h_std_m, heading_blend_ratio
from rtkdr.core.slope import accel_weight, displacement_2d_m, slope_from_accel_rad
from rtkdr.core.types import Imu, Mode, WheelSpeed, YawRate
from rtkdr.core.validation import fit_heading, interval_dr_error_m

DEG = math.pi / 180.0


# ---------------------------------------------------------------- conventions
@pytest.mark.parametrize("yaw_deg, heading_deg", [(90, 0), (0, 90), (-90, 180), (180, 270), (45, 45)])
def test_compass_heading_from_grid_yaw(yaw_deg, heading_deg):
    assert compass_deg_from_yaw(math.radians(yaw_deg)) == pytest.approx(heading_deg % 360, abs=1e-9)
    assert wrap_pi(yaw_from_compass_deg(heading_deg) - math.radians(yaw_deg)) == pytest.approx(0, abs=1e-12)


def test_compass_heading_is_in_0_360():
    for yaw in np.linspace(-10, 10, 2001):
        h = compass_deg_from_yaw(float(yaw))
        assert 0.0 <= h < 360.0


# ---------------------------------------------------------------- 3.1
def test_slope_at_rest_on_known_incline():
    theta = math.atan(0.06)  # 6 % grade
    assert slope_from_accel_rad(G_MPS2 * math.sin(theta), G_MPS2 * math.cos(theta), 0.0, 0.0) == pytest.approx(theta, abs=1e-12)
    # a mount pitch of 2 deg adds to what the IMU sees and is subtracted back
    mu = 2 * DEG
    assert slope_from_accel_rad(G_MPS2 * math.sin(theta + mu), G_MPS2 * math.cos(theta + mu), 0.0, mu) == pytest.approx(theta, abs=1e-12)


def test_accel_weight_falls_with_acceleration():
    w0 = accel_weight(0.01, 0.0, 1.0, 0.5)
    assert w0 == pytest.approx(0.01)
    assert accel_weight(0.01, 0.5, 1.0, 0.5) == pytest.approx(w0 / 2)
    assert accel_weight(0.01, 3.0, 1.0, 0.5) < w0 / 5
    assert accel_weight(10.0, 0.0, 1.0, 0.5) == 1.0


def test_displacement_2d():
    assert displacement_2d_m(100.0, math.atan(0.08)) == pytest.approx(100.0 / math.sqrt(1 + 0.08**2), rel=1e-12)


def _engine_slope(truth, **kw):
    eng = Engine(Params())
    steps = run(eng, sensor_samples(truth, **kw))
    return np.array([s.slope_rad for s in steps])


def test_engine_slope_at_rest_on_incline():
    theta = math.atan(0.05)
    truth = make_truth(20.0, lambda t: 0.0, lambda t: 0.0, lambda t: theta)
    slope = _engine_slope(truth, gnss_rate_hz=0.0001)
    assert slope[-1] == pytest.approx(theta, abs=1e-6)  # exact accelerometers at rest


def test_engine_slope_while_accelerating_on_incline():
    """At rest 8 s on 4 %, then 2 m/s^2 uphill for 10 s: whpAcc is taken out of accX (0.15 deg throughout)."""
    theta = math.atan(0.04)
    truth = make_truth(18.0, lambda t: max(0.0, 2.0 * (t - 8.0)), lambda t: 0.0, lambda t: theta)
    slope = _engine_slope(truth, gnss_rate_hz=0.0001)
    accelerating = truth.t_s > truth.t_s[0] + 8.0
    assert np.max(np.abs(slope[accelerating] - theta)) < 0.15 * DEG
    # without subtracting whpAcc the accelerometer slope would be off by atan(2/9.8) ~ 11.5 deg
    naive = slope_from_accel_rad(2.0 + G_MPS2 * math.sin(theta), G_MPS2 * math.cos(theta), 0.0, 0.0)
    assert abs(naive - theta) > 10 * DEG


def test_no_imu_means_level_road():
    truth = make_truth(10.0, lambda t: 10.0, lambda t: 0.0, lambda t: 0.05)
    eng = Engine(Params())
    steps = run(eng, sensor_samples(truth, imu=False, gnss_rate_hz=0.0001))
    assert not eng.imu_seen
    assert all(s.slope_rad == 0.0 for s in steps)


# ---------------------------------------------------------------- 3.2
def test_dr_on_a_circle_of_known_radius():
    """Constant 10 m/s, one turn in 30 s: radius 47.75 m; the full turn returns to the start (< 1 mm)."""
    v, rate, n = 10.0, 100.0, 3000
    w = 2 * math.pi / (n / rate)
    e = n_ = 0.0
    yaw = 0.3
    pts = []
    for _ in range(n):
        e, n_, yaw = dr_step(e, n_, yaw, v / rate, w / rate)
        pts.append((e, n_))
    pts = np.array(pts)
    centre = np.array([-v / w * math.sin(0.3), v / w * math.cos(0.3)])  # R to the left of the start
    radius = np.hypot(*(pts - centre).T)
    assert radius.mean() == pytest.approx(v / w, abs=1e-3)
    assert radius.std() < 1e-3
    assert math.hypot(e, n_) < 1e-3


def test_yaw_rate_integral_is_the_trapezoid_of_the_samples():
    """Known answers [rad]: linear between samples, held past the newest one and across a gap."""
    yi = YawRateIntegral()
    assert yi.at(5.0) == 0.0  # no sample yet
    for t, r in ((0.0, 0.0), (0.2, 1.0), (0.4, 2.0)):
        yi.add(t, r, max_gap_s=0.5)
    assert yi.at(0.4) == pytest.approx(0.5 * 1.0 * 0.2 + 0.5 * 3.0 * 0.2, abs=1e-12)  # 0.4
    assert yi.at(0.5) == pytest.approx(0.4 + 2.0 * 0.1, abs=1e-12)  # held at 2 rad/s
    yi.add(1.5, 5.0, max_gap_s=0.5)  # a 1.1 s gap: held at the older rate, not a trapezoid to 5
    assert yi.at(1.5) == pytest.approx(0.4 + 2.0 * 1.1, abs=1e-12)


@pytest.mark.parametrize("rate_hz", [5.0, 50.0])
def test_dr_heading_through_a_curve_entry_at_can_rates(rate_hz):
    """Yaw rate ramped 0 -> 5 deg/s over 5 s at 10 m/s, wheels and yaw rate on the same CAN stamps: the odometry
    heading is the exact integral (0.5 x 5 deg/s x 5 s = 12.5 deg) within 0.005 deg. The newest rate x dt
    (the paper's formula as written) leads by dt/2 x 5 deg/s: 0.5 deg at 5 Hz."""
    ramp_dps = 1.0  # deg/s per s
    eng = Engine(Params())
    n = int(5.0 * rate_hz)
    for k in range(n + 1):
        t = 1000.0 + k / rate_hz
        eng.add(YawRate(t, math.radians(ramp_dps * (t - 1000.0))))
        eng.add(WheelSpeed(t, 10.0))
    assert math.degrees(eng.odometry.yaw_rad) == pytest.approx(0.5 * ramp_dps * 5.0**2, abs=0.005)


def test_interval_increments_compose_from_any_heading():
    poses = [(0.0, 0.0, 0.1), (3.0, 1.0, 0.3), (7.0, 4.0, 0.9), (8.0, 9.0, 1.6)]
    incs = [relative_increment(*a, *b) for a, b in zip(poses, poses[1:])]
    # replayed from the first pose they reproduce the last
    e, n, yaw = replay_increments(*poses[0], incs)
    assert (e, n, yaw) == pytest.approx(poses[-1], abs=1e-12)
    # replayed from a rotated, shifted start they give the rotated, shifted result
    rot = 0.7
    e2, n2, yaw2 = replay_increments(10.0, -5.0, poses[0][2] + rot, incs)
    de, dn = poses[-1][0] - poses[0][0], poses[-1][1] - poses[0][1]
    c, s = math.cos(rot), math.sin(rot)
    assert (e2, n2) == pytest.approx((10.0 + c * de - s * dn, -5.0 + s * de + c * dn), abs=1e-12)
    assert yaw2 == pytest.approx(poses[-1][2] + rot)
    assert compose(*poses[0], incs[0]) == pytest.approx(poses[1], abs=1e-12)


# ---------------------------------------------------------------- 3.3
def test_five_point_heading_on_a_known_curve():
    """A parabola north = east^2 / 40 driven with east = 10 t: tangent at the middle is exact."""
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4]) + 100.0
    east = 10.0 * (t - 100.0) + 3.0
    north = east**2 / 40.0
    fit = fit_heading(t.tolist(), east.tolist(), north.tolist())
    slope_mid = 2 * east[2] / 40.0
    assert fit.course_rad == pytest.approx(math.atan2(slope_mid, 1.0), abs=1e-9)
    assert fit.speed_mps == pytest.approx(10.0 * math.hypot(1.0, slope_mid), rel=1e-9)


def test_five_point_heading_on_a_circle_uneven_times():
    """Circle radius 30 m at 15 m/s, jittered epochs: tangent at the middle fix within 0.05 deg."""
    R, v = 30.0, 15.0
    t = np.array([0.0, 0.098, 0.203, 0.297, 0.401])
    ang = v / R * t
    fit = fit_heading(t.tolist(), (R * np.cos(ang)).tolist(), (R * np.sin(ang)).tolist())
    assert wrap_pi(fit.course_rad - (ang[2] + math.pi / 2)) == pytest.approx(0.0, abs=0.05 * DEG)


def test_interval_dr_error_zero_for_consistent_gnss():
    incs = [relative_increment(0, 0, 0, 10, 0, 0.1), relative_increment(10, 0, 0.1, 20, 1, 0.2)]
    assert interval_dr_error_m(0, 0, 0, incs, 20, 1) == pytest.approx(0.0, abs=1e-12)
    assert interval_dr_error_m(0, 0, 0, incs, 23, 5) == pytest.approx(5.0, abs=1e-12)


def test_gnss_jump_breaks_trust():
    """A 5 m jump while the receiver claims RTK fixed: the validation error flags it and trust is lost."""
    truth = make_truth(40.0, lambda t: 15.0, lambda t: 0.02)
    samples = sensor_samples(truth)
    t_jump = truth.t_s[0] + 30.0
    from rtkdr.core.types import GnssPosition

    samples = [s._replace(east_m=s.east_m + 5.0) if isinstance(s, GnssPosition) and s.t_s >= t_jump else s for s in samples]
    steps = run(Engine(Params()), samples)
    before = [s for s in steps if t_jump - 5 < s.t_s < t_jump]
    after = [s for s in steps if t_jump + 0.05 < s.t_s < t_jump + 0.5]
    assert all(s.gnss_trusted for s in before)
    assert not any(s.gnss_trusted for s in after)
    assert max(s.validation_error_m for s in after if math.isfinite(s.validation_error_m)) > 4.0


# ---------------------------------------------------------------- 3.4
def test_binary_controller_converges_with_adaptive_step():
    truth_value = 0.37
    c = BinaryIController(0.0, 0.01, 0.0005, 0.1, 3.0)
    for _ in range(80):
        c.update(1 if c.value < truth_value else -1)
    assert abs(c.value - truth_value) < 0.001
    assert c.flips >= 6


def test_drift_controller_converges_to_known_offset():
    """0.3 deg/s offset, noisy yaw rate, RTK fixes: after 5 minutes within 0.02 deg/s (target of issue 3)."""
    offset = 0.3 * DEG
    truth = make_truth(300.0, lambda t: 15.0, lambda t: 0.05 * math.sin(t / 15.0))
    samples = sensor_samples(truth, yaw_offset_rps=offset, yaw_noise_rps=0.05 * DEG, gnss_noise_m=0.01, seed=3)
    eng = Engine(Params())
    run(eng, samples)
    assert abs(eng.calibration().yaw_offset_rps - offset) < 0.02 * DEG


def test_mount_angle_controller_converges_to_known_angle():
    """2 deg mount pitch on rolling 5 % hills, RTK heights: after 5 minutes within 0.3 deg."""
    mount = 2.0 * DEG
    truth = make_truth(300.0, lambda t: 15.0, lambda t: 0.0, lambda t: math.atan(0.05 * math.sin(t / 20.0)))
    samples = sensor_samples(truth, mount_pitch_rad=mount, gnss_noise_m=0.01, seed=4)
    eng = Engine(Params())
    steps = run(eng, samples)
    assert abs(eng.calibration().mount_pitch_rad - mount) < 0.3 * DEG
    # and the slope estimate is then right to ~0.3 deg
    late = np.array([s.slope_rad for s in steps[-3000:]])
    true_late = truth.slope_rad[-3000:]
    assert np.sqrt(np.mean((late - true_late) ** 2)) < 0.4 * DEG


def test_wheel_scale_learned_from_gnss():
    """Wheels reading 2.5 % high: after 5 minutes the scale is within 0.2 % of 1/1.025."""
    truth = make_truth(300.0, lambda t: 20.0, lambda t: 0.0)
    eng = Engine(Params())
    run(eng, sensor_samples(truth, wheel_scale=1.025, gnss_noise_m=0.01, seed=5))
    assert eng.calibration().wheel_scale * 1.025 == pytest.approx(1.0, abs=0.002)


# ---------------------------------------------------------------- 3.5
def test_heading_blend_ratio_grows_with_time_and_distance():
    r = lambda ts, dm: heading_blend_ratio(ts, dm, 10.0, 300.0, 0.02, 0.5)  # noqa: E731
    assert r(0.0, 0.0) == 0.02
    assert r(1.0, 0.0) < r(2.0, 0.0) < r(2.0, 30.0)
    assert r(100.0, 0.0) == 0.5


def test_correction_step_is_linear_and_bounded():
    speed = correction_speed_mps(4.0, 0.5, 0.05, 2.0)
    assert speed == 2.0  # 4 m in 0.5 s would be 8 m/s: clipped
    ce, cn = 3.0, 4.0
    moved = []
    while ce or cn:
        de, dn = correction_step(ce, cn, speed, 0.01)
        moved.append(math.hypot(de, dn))
        ce, cn = ce - de, cn - dn
    assert max(moved) <= speed * 0.01 + 1e-12
    assert sum(moved) == pytest.approx(5.0)
    assert len(moved) == 250  # linear: 5 m at 2 m/s in 10 ms steps


def test_position_blending_never_steps_more_than_its_limit():
    """A trusted fix 3 m off: the output converges linearly; no step exceeds driven distance + limit."""
    truth = make_truth(60.0, lambda t: 10.0, lambda t: 0.0)
    samples = sensor_samples(truth)
    t_shift = truth.t_s[0] + 20.0
    from rtkdr.core.types import GnssPosition

    # the GNSS moves by 3 m slowly enough to stay trusted (0.1 m/s), so it is blended in
    samples = [s._replace(north_m=s.north_m + min(3.0, max(0.0, (s.t_s - t_shift) * 0.1))) if isinstance(s, GnssPosition) else s for s in samples]
    p = Params()
    steps = run(Engine(p), samples)
    e = np.array([s.east_m for s in steps])
    n = np.array([s.north_m for s in steps])
    t = np.array([s.t_s for s in steps])
    fused = np.array([s.mode != Mode.INIT for s in steps])
    ok = np.isfinite(e)
    step = np.hypot(np.diff(e[ok]), np.diff(n[ok]))
    driven = 10.0 * np.diff(t[ok])
    after_init = fused[ok][:-1]  # steps that start from a fused output
    assert (step - driven)[after_init].max() <= p.fusion.max_correction_mps * 0.01 + 1e-9
    # the steps before and into initialisation are bounded by the same 0.3 m as any (the limit)
    assert (step - driven).max() <= 0.3
    # and the output did follow the GNSS: the last output is within 5 cm of it north-wise
    assert n[-1] - np.interp(t[-1], truth.t_s, truth.north_m) == pytest.approx(3.0, abs=0.05)


def test_error_estimate_grows_with_distance_and_resets_on_gnss():
    truth = make_truth(90.0, lambda t: 15.0, lambda t: 0.01)
    samples = sensor_samples(truth, gnss_gaps=((30.0, 60.0),), gnss_std_m=0.02)
    steps = run(Engine(Params()), samples)
    t0 = truth.t_s[0]
    outage = [s for s in steps if t0 + 31 < s.t_s < t0 + 60]
    h = np.array([s.h_std_m for s in outage])
    assert np.all(np.diff(h) >= 0.0)  # grows, never shrinks, while GNSS is missing
    assert h[-1] > h[0] + 0.5  # 450 m of DR: the estimate has grown by decimetres
    assert all(s.mode == Mode.DR for s in outage[200:])
    back = [s for s in steps if s.t_s > t0 + 65]
    assert back[-1].h_std_m < 0.05  # reset to the receiver's std (0.02 m) once the correction converged
    assert back[-1].mode == Mode.GNSS


def test_grow_h_std():
    assert grow_h_std_m(1.0, 100.0, 0.0, 0.003) == pytest.approx(1.3)
    assert grow_h_std_m(1.0, -100.0, 0.01, 0.0) == pytest.approx(1.0 + 100 * math.sin(0.01))


# ---------------------------------------------------------------- initialisation and the engine contract
def test_output_says_init_until_gnss_and_motion():
    eng = Engine(Params())
    truth = make_truth(20.0, lambda t: 0.0 if t < 10 else 10.0, lambda t: 0.0)
    steps = run(eng, sensor_samples(truth))
    early = [s for s in steps if s.t_s < truth.t_s[0] + 9.5]
    assert all(s.mode == Mode.INIT and math.isnan(s.yaw_rad) for s in early)
    # parked: the position is the fix itself (no heading yet), error the receiver's std
    parked = early[-1]
    assert parked.east_m == pytest.approx(truth.east_m[0], abs=1e-9) and parked.h_std_m == pytest.approx(0.02)
    assert steps[-1].mode in (Mode.GNSS, Mode.BLEND)
    assert steps[-1].east_m == pytest.approx(truth.east_m[-1], abs=0.05)


def test_engine_counts_what_it_ignores():
    eng = Engine(Params())
    eng.add(WheelSpeed(1.0, 1.0))
    assert eng.add(WheelSpeed(1.0, 1.0)) is None
    eng.add(YawRate(1.0, math.nan))
    eng.add(Imu(1.0))
    assert eng.rejections["wheels: time not increasing"] == 1
    assert eng.rejections["yaw_rate: nan/inf"] == 1
    assert eng.rejections["imu: nan/inf"] == 1


def test_core_imports_with_numpy_alone():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import rtkdr.core\n"
        "bad = [m for m in ('pyproj','typer','rich','matplotlib','pandas','pyarrow','cantools','can') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)

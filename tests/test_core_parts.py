"""The engine's parts, each on its own (issue 12): input monitor, odometry, calibrator, epochs and validation,
the two fusions; and the arrow rule: rtkdr.core imports nothing outside core (and numpy)."""

from __future__ import annotations

import ast
import math
import sys
from collections import Counter
from pathlib import Path

import pytest

from rtkdr.core import Params
from rtkdr.core.calibrator import WARM_START_STEPS, Calibration, Calibrator
from rtkdr.core.dr import OdoPose
from rtkdr.core.ekf_fusion import EkfFusion
from rtkdr.core.epochs import Epoch, EpochBuffer
from rtkdr.core.inputs import BAD_FIX, InputMonitor
from rtkdr.core.monitor import Flag
from rtkdr.core.odometry import Odometry
from rtkdr.core.paper_blend import PaperBlend
from rtkdr.core.types import GnssPosition, Reason, Stream, WheelSpeeds, YawRate

CORE = Path(__file__).resolve().parents[1] / "src" / "rtkdr" / "core"


def test_core_imports_nothing_outside_core():
    """Arrows point one way: every module of rtkdr.core imports the standard library, numpy or rtkdr.core only."""
    bad = []
    for path in sorted(CORE.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                ok = top in sys.stdlib_module_names or top == "numpy" or name == "rtkdr.core" or name.startswith("rtkdr.core.")
                if not ok:
                    bad.append(f"{path.name}: {name}")
    assert not bad, bad


def test_core_functions_fit_a_screen():
    """Issue 12: no function in core/ longer than 80 lines."""
    long = []
    for path in sorted(CORE.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > 80:
                long.append(f"{path.name}:{node.name} {node.end_lineno - node.lineno + 1} lines")
    assert not long, long


# ---------------------------------------------------------------------- input monitor
def monitor() -> InputMonitor:
    return InputMonitor(Params(), Counter())


def test_time_guard_drops_duplicates_and_older_samples_and_counts_them():
    m = monitor()
    assert m.admit(Stream.WHEELS, 10.0)
    assert not m.admit(Stream.WHEELS, 10.0)  # the same stamp again
    assert not m.admit(Stream.WHEELS, 9.99)  # older
    assert not m.admit(Stream.WHEELS, math.nan)
    assert m.rejections["wheels: time not increasing"] == 1
    assert m.rejections["wheels: out of order (older than the last sample)"] == 1
    assert m.rejections["wheels: nan/inf or implausible time stamp"] == 1
    assert set(m.events.last) == {Flag.DUPLICATE, Flag.OUT_OF_ORDER, Flag.NAN_INPUT}


def test_regular_5hz_can_is_not_silent_while_its_rate_is_first_measured():
    """Wheels and yaw rate at 5 Hz on the same stamps (yaw first, as the merge orders ties) from the first sample:
    the configured 0.2 s time-out is a guess until the period is measured; no bridged step, no wheel sample
    dropped as 'time not increasing' (13 of each on a simulated deep-urban drive before)."""
    from rtkdr.core import Engine
    from rtkdr.core.types import WheelSpeed

    eng = Engine(Params())
    for k in range(50):
        t = 1000.0 + k * 0.2 + 1e-7 * (k % 3)  # logger jitter: some gaps a hair over 0.2 s
        eng.add(YawRate(t, 0.0))
        eng.add(WheelSpeed(t, 10.0))
    assert eng.rejections["wheels: silent, bridged step"] == 0
    assert eng.rejections["wheels: time not increasing"] == 0


def test_limits_follow_the_measured_rate():
    """A 4 Hz speed stream: stale after 2.5 periods (0.625 s), not after the configured 0.2 s."""
    m = monitor()
    for k in range(40):
        assert m.admit(Stream.WHEELS, 100.0 + 0.25 * k)
    assert m.limits.wheel_timeout_s == pytest.approx(2.5 * 0.25, rel=1e-9)
    assert m.limits.max_gap_s == pytest.approx(2.5 * 0.25, rel=1e-9)
    assert m.limits.yaw_timeout_s == Params().dr.yaw_rate_timeout_s  # the yaw stream has not been seen


def test_yaw_spike_replaced_by_the_last_good_value():
    m = monitor()
    for k in range(10):
        assert m.yaw_rate_sample(YawRate(100.0 + 0.02 * k, 0.01), 0.0) is not None
    m.yaw_rate_sample(YawRate(100.2, 3.0), 0.0)  # 172 deg/s: beyond any car
    assert m.yaw_raw_rps == 0.01
    assert m.rejections["yaw_rate: spike replaced by the last good value"] == 1


def test_single_wheel_glitch_rebuilt_from_its_axle_partner():
    m = monitor()
    m.yaw_rate_sample(YawRate(100.0, 0.0), 0.0)
    assert m.wheel_speeds_sample(WheelSpeeds(100.0, 10.0, 10.0, 10.0, 10.0), 0.0) == (100.0, 10.0)
    t, v = m.wheel_speeds_sample(WheelSpeeds(100.02, 10.0, 10.0, 0.0, 10.0), 0.0)  # rear-left reads 0
    assert v == pytest.approx(10.0, abs=1e-9)
    assert m.rejections["wheels: one wheel rebuilt from its axle partner"] == 1


def test_wheel_dropout_bridged_at_the_last_speed():
    """20 m/s to 0 in one 20 ms step is 1000 m/s^2: a dropout, bridged (no GNSS or IMU says the car stopped)."""
    m = monitor()
    assert m.wheel_speed_check(100.0, 20.0, False) == (20.0, False, False)
    assert m.wheel_speed_check(100.02, 0.0, False) == (20.0, False, True)
    assert m.rejections["wheels: dropout bridged at the last speed"] == 1


def test_gnss_checks():
    m = monitor()
    assert m.gnss_sample(GnssPosition(100.0, math.nan, 0.0), 0.0, 0.0) is BAD_FIX
    g = m.gnss_sample(GnssPosition(100.1, 5.0, 6.0, 0.0, 4, 1e154), 0.0, 0.0)
    assert g is not None and math.isnan(g.h_std_m)  # an absurd std is no std: the fix type's default is used
    assert m.rejections["gnss: implausible std (the fix type's default used)"] == 1
    assert m.gnss_sample(GnssPosition(100.2, 5.0, 6.0, 0.0, 4, 0.02), 10.0, 0.0) is None  # repeated while moving
    assert m.rejections["gnss: frozen position while moving"] == 1


def test_bridge_speed_only_once_the_speed_sensor_is_silent():
    m = monitor()
    m.t_engine = 100.0
    m.before_step(100.0, False, False, 0.0)
    assert m.bridge_speed(100.3, 12.0, False) is None  # the wheels' period not measured yet: the time-out is a guess
    assert m.admit(Stream.WHEELS, 99.95) and m.admit(Stream.WHEELS, 100.0)  # 20 Hz: wheel_timeout_s stays 0.2
    assert m.bridge_speed(100.1, 12.0, False) is None  # 0.1 s: not silent yet
    assert m.bridge_speed(100.3, 12.0, False) == 12.0  # no GNSS speed: the last speed
    assert m.rejections["wheels: silent, bridged step"] == 1


# ---------------------------------------------------------------------- odometry
def test_odometry_since_rotates_into_the_fused_frame():
    odo = Odometry(100)
    odo.start(0.0)
    odo.step(1.0, 10.0, 10.0, 0.0, 0.0)  # 10 m straight along odometry east
    base = odo.history.at(0.0)
    de, dn = odo.since(base, math.pi / 2)  # the fused frame has the car heading north
    assert de == pytest.approx(0.0, abs=1e-12) and dn == pytest.approx(10.0, abs=1e-12)
    assert odo.at(0.5).east_m == pytest.approx(5.0)  # interpolated
    assert odo.yaw_now(0.1, base) == pytest.approx(0.1)  # no turn since


def test_odometry_climb_follows_the_slope():
    odo = Odometry(10)
    odo.start(0.0)
    slope = 0.05
    odo.step(1.0, 100.0, 100.0 * math.cos(slope), slope, 0.0)
    assert odo.climb_m == pytest.approx(100.0 * math.sin(slope), rel=1e-12)
    assert odo.east_m == pytest.approx(100.0 * math.cos(slope), rel=1e-12)


# ---------------------------------------------------------------------- calibrator
def test_calibrator_corrections_are_clipped_and_report_the_latency_change():
    p = Params()
    cal = Calibrator(p, Calibration())
    d_lat = cal.correct(math.radians(50.0), 0.5, 0.05)
    assert cal.drift.value == pytest.approx(math.radians(p.drift.max_offset_dps))
    assert cal.scale.value == pytest.approx(1.0 + p.scale.max_error_frac)
    assert d_lat == pytest.approx(0.05) and cal.latency.value == pytest.approx(0.05)
    assert cal.correct(0.0, 0.0, 0.0) == 0.0


def test_warm_start_keeps_the_calibration_and_starts_with_fine_steps():
    p = Params()
    cal = Calibrator(p, Calibration(yaw_offset_rps=0.003, wheel_scale=1.01, learned=True))
    assert cal.drift.value == 0.003 and cal.scale.value == 1.01
    assert cal.drift.step <= WARM_START_STEPS * cal.drift.step_min
    assert cal.calibration() == Calibration(0.003, 0.0, 1.01, 0.0, learned=True)


def test_offset_observed_at_rest_converges_to_the_raw_rate():
    cal = Calibrator(Params(), Calibration())
    for _ in range(200):
        cal.observe_offset_at_rest(0.004, 0.05)
    assert cal.drift.value == pytest.approx(0.004, rel=1e-4)
    frozen = Calibrator(Params().with_overrides({"drift.enabled": False}), Calibration())
    frozen.observe_offset_at_rest(0.004, 1.0)
    assert frozen.drift.value == 0.0


def test_calibration_notes_say_why_the_mount_was_not_learned():
    cal = Calibrator(Params(), Calibration())
    assert cal.notes(imu_seen=False) == ["mount pitch not learned (no IMU samples): the slope uses the calibration it started with"]


# ---------------------------------------------------------------------- epochs and validation (3.3)
def straight_epochs(buf: EpochBuffer, n: int, heading_rad: float, speed_mps: float = 10.0, rate_hz: float = 5.0,
                    jump_m: float = 0.0) -> list[Epoch]:
    """Fixes on a straight line; the odometry frame is the plane frame (yaw 0 = heading). The last fix jumps."""
    out = []
    for k in range(n):
        t = 100.0 + k / rate_hz
        d = speed_mps * (t - 100.0)
        e, nn = d * math.cos(heading_rad), d * math.sin(heading_rad)
        odo = OdoPose(t, e, nn, heading_rad, d, 0.0)
        if k == n - 1:
            e += jump_m
        ep = Epoch(t, e, nn, 0.0, 4, 0.02, odo, False)
        assert buf.append(ep)
        out.append(ep)
    return out


def epoch_buffer(widened: bool = True) -> EpochBuffer:
    p = Params()
    return EpochBuffer(p, InputMonitor(p, Counter()).limits, widened=widened, calibration_std=lambda: (0.0, 0.0))


@pytest.mark.parametrize("widened", [True, False])
def test_fit_heading_on_a_straight_line_is_exact(widened):
    buf = epoch_buffer(widened)
    heading = math.radians(30.0)
    straight_epochs(buf, 5, heading)
    h = buf.fit_heading()
    assert h is not None and h.gps_yaw == pytest.approx(heading, abs=1e-9) and h.gps_speed == pytest.approx(10.0, rel=1e-9)
    assert h is buf.epochs[2]  # the middle of the 5-fix window


def test_epoch_not_newer_is_refused():
    buf = epoch_buffer()
    straight_epochs(buf, 2, 0.0)
    odo = OdoPose(100.2, 2.0, 0.0, 0.0, 2.0, 0.0)
    assert not buf.append(Epoch(100.2, 2.0, 0.0, 0.0, 4, 0.02, odo, False))


def test_validation_trusts_agreement_and_latches_on_a_jump():
    buf = epoch_buffer()
    scratch = epoch_buffer()
    for ep in straight_epochs(scratch, 12, 0.4):  # one at a time, as the engine does: append, fit, validate
        assert buf.append(ep)
        buf.fit_heading()
        buf.validate(ep, ep.t_s, initialised=True)
    assert buf.trusted and buf.error_m == pytest.approx(0.0, abs=1e-9) and not buf.latched
    t = 100.0 + 12 / 5.0
    odo = OdoPose(t, 10.0 * (t - 100.0) * math.cos(0.4), 10.0 * (t - 100.0) * math.sin(0.4), 0.4, 10.0 * (t - 100.0), 0.0)
    bad = Epoch(t, odo.east_m + 3.0, odo.north_m, 0.0, 4, 0.02, odo, False)  # 3 m east of where DR says
    assert buf.append(bad)
    buf.validate(bad, t, initialised=True)
    assert buf.error_m == pytest.approx(3.0, abs=1e-6) and not buf.trusted and buf.latched


def _after_outage(buf: EpochBuffer, heading_rad: float, jump_m: float, dr_yaw_std: float) -> list[Epoch]:
    """Four 1 Hz fixes on a straight line, as after a tunnel: each carries the fused heading (no GPS heading can
    be fitted yet: fit_points is 5); the last one ``jump_m`` east of where DR says."""
    out = []
    for k in range(4):
        t = 500.0 + k
        d = 15.0 * k
        odo = OdoPose(t, d * math.cos(heading_rad), d * math.sin(heading_rad), heading_rad, d, 0.0)
        ep = Epoch(t, odo.east_m + (jump_m if k == 3 else 0.0), odo.north_m, 0.0, 1, 2.0, odo, False)
        ep.dr_yaw, ep.dr_yaw_std = heading_rad, dr_yaw_std
        assert buf.append(ep)
        assert buf.fit_heading() is None
        buf.validate(ep, t, initialised=True)
        out.append(ep)
    return out


def test_validation_after_an_outage_replays_from_the_fused_heading():
    """Issue 11: with no GPS heading yet (the first fixes after a tunnel) the epoch before replays interval DR
    with the fused heading, so GNSS is trusted after consecutive_epochs + 1 fixes instead of a heading fit later;
    the fused heading's std widens the threshold, and a jump is still refused."""
    buf = epoch_buffer()
    _after_outage(buf, 0.7, 0.0, math.radians(0.5))
    assert buf.error_m == pytest.approx(0.0, abs=1e-9) and buf.trusted and not buf.latched
    # the threshold: max_error + error_per_m x 15 m + 15 m x tan(0.5 deg); not the fixes' std (over one second a
    # metre-level fix moves by its white noise, and a portal's multipath ramp must fail)
    vp = Params().validation
    expected = vp.max_error_m + vp.error_per_m * 15.0 + 15.0 * math.tan(math.radians(0.5))
    assert buf.threshold_m == pytest.approx(expected, rel=1e-9)
    jumped = epoch_buffer()
    _after_outage(jumped, 0.7, 12.0, math.radians(0.5))
    # ... refused, but not latched: the fused heading may be what is wrong (a latch would hold GNSS off)
    assert jumped.error_m == pytest.approx(12.0, abs=1e-6) and not jumped.trusted and not jumped.latched
    paper = epoch_buffer(widened=False)  # the paper's validation waits for a GPS heading
    _after_outage(paper, 0.7, 0.0, math.radians(0.5))
    assert math.isnan(paper.error_m) and not paper.trusted
    # only after an outage: max_fit_s after the gap, the fused heading is no base any more
    late = epoch_buffer()
    for k in range(int(Params().validation.max_fit_s) + 2):
        odo = OdoPose(500.0 + k, 15.0 * k, 0.0, 0.0, 15.0 * k, 0.0)
        ep = Epoch(500.0 + k, 15.0 * k, 0.0, 0.0, 1, 2.0, odo, False)
        ep.dr_yaw, ep.dr_yaw_std = 0.0, math.radians(0.5)
        assert late.append(ep)
        late.validate(ep, ep.t_s, initialised=True)
    assert math.isnan(late.error_m)


# ---------------------------------------------------------------------- the fusions
def fusion(kind: type, **over):
    p = Params().with_overrides(over) if over else Params()
    rej: Counter = Counter()
    mon = InputMonitor(p, rej)
    odo = Odometry(100)
    odo.start(100.0)
    cal = Calibrator(p, Calibration())
    buf = EpochBuffer(p, mon.limits, widened=kind is EkfFusion, calibration_std=lambda: (0.0, 0.0))
    args = (p, cal, odo, buf, mon.limits, rej)
    f = kind(*args, clockmon=mon.clockmon) if kind is EkfFusion else kind(*args)
    return f, odo, buf


def test_ekf_position_update_is_the_kalman_gain_known_answer():
    """P = diag(sigma^2) for east/north: a trusted fix d metres away moves the estimate by d sigma^2 / (sigma^2 + r)."""
    f, odo, buf = fusion(EkfFusion, **{"ekf.corr_time_fixed_s": 0.0})
    base = odo.history.at(100.0)
    heading = Epoch(100.0, 0.0, 0.0, 0.0, 4, 0.5, base, False)
    heading.gps_yaw, heading.gps_yaw_std, heading.usable_heading = 0.0, 0.01, True
    f.initialise(Epoch(100.0, 0.0, 0.0, 0.0, 4, 0.5, base, False), heading, 100.0, 0.0)
    sigma2 = f.P[0][0]
    assert sigma2 == pytest.approx(0.25)
    buf.trusted, buf.trusted_since = True, 0.0
    fix = Epoch(100.0, 0.3, -0.2, 0.0, 4, 0.5, base, False)
    f.update(fix, None, 101.0, standstill=False, imu_seen=False)
    k = sigma2 / (sigma2 + 0.25)
    assert f.reason == Reason.NONE
    assert f.corr_east_m == pytest.approx(0.3 * k, rel=1e-9) and f.corr_north_m == pytest.approx(-0.2 * k, rel=1e-9)
    # the position variance never goes below one fix's (floor 0.5 std^2 per axis)
    assert f.P[0][0] == pytest.approx(0.125) and f.P[1][1] == pytest.approx(0.125)


@pytest.mark.parametrize("kind", [EkfFusion, PaperBlend])
def test_untrusted_fix_is_refused_with_its_reason(kind):
    f, odo, buf = fusion(kind)
    base = odo.history.at(100.0)
    heading = Epoch(100.0, 0.0, 0.0, 0.0, 4, 0.02, base, False)
    heading.gps_yaw, heading.gps_yaw_std, heading.usable_heading = 0.0, 0.01, True
    f.initialise(heading, heading, 100.0, 0.0)
    buf.trusted = False
    f.update(Epoch(100.0, 5.0, 0.0, 0.0, 4, 0.02, base, False), None, 101.0, standstill=False, imu_seen=False)
    assert f.reason == Reason.NOT_TRUSTED and f.rejections[Reason.NOT_TRUSTED] == 1
    assert f.corr_east_m == 0.0
    f.update(Epoch(100.0, 5.0, 0.0, 0.0, 0, 0.02, base, False), None, 101.0, standstill=False, imu_seen=False)
    assert f.reason == Reason.FIX_TYPE


@pytest.mark.parametrize("kind", [EkfFusion, PaperBlend])
def test_predict_moves_the_pose_and_grows_its_error(kind):
    f, odo, buf = fusion(kind)
    base = odo.history.at(100.0)
    heading = Epoch(100.0, 0.0, 0.0, 0.0, 4, 0.02, base, False)
    heading.gps_yaw, heading.gps_yaw_std, heading.usable_heading = math.pi / 2, 0.01, True
    f.initialise(heading, heading, 100.0, 0.0)
    h0, _ = f.errors(100.0)
    for _ in range(100):
        f.predict(0.1, 1.0, 0.0, True, False, 0.0)
    assert f.east_m == pytest.approx(0.0, abs=1e-9) and f.north_m == pytest.approx(100.0, rel=1e-12)
    h1, hdg1 = f.errors(110.0)
    assert h1 > h0 and hdg1 > 0.0


def test_one_units_module():
    """Issue 12.6: the degree and gravity factors are defined once, in rtkdr.core.units."""
    src = CORE.parent
    pattern = ("pi / 180", "180.0 / math.pi", "180 / math.pi", "9.80665")
    local = [f"{p.relative_to(src)}:{i}" for p in sorted(src.rglob("*.py")) if p.name != "units.py"
             for i, line in enumerate(p.read_text().splitlines(), 1) if any(x in line for x in pattern)]
    assert not local, local


def test_state_puts_every_value_in_its_field():
    """Engine.state() builds StepOutput positionally (speed): each field must hold the value its name says."""
    import typing

    from rtkdr.core import Engine, StepOutput
    from rtkdr.core.types import Imu, Mode, Status, WheelSpeed

    e = Engine(Params())
    out = None
    for k in range(1500):  # 15 s at 100 Hz, a fix every 0.1 s, driving east at 10 m/s with a slight turn
        t = 0.01 * k
        e.add(YawRate(t_s=t, yaw_rate_rps=0.01))
        e.add(Imu(t_s=t, acc_x_mps2=0.0, acc_z_mps2=9.80665, gyro_y_rps=0.0))
        out = e.add(WheelSpeed(t_s=t, speed_mps=10.0))
        if k % 10 == 0:
            e.add(GnssPosition(t_s=t, east_m=10.0 * t, north_m=0.0, fix=4, h_std_m=0.02))
    assert out is not None and out.mode != Mode.INIT
    hints = typing.get_type_hints(StepOutput)
    for name in StepOutput._fields:
        kind = {"float": float, "bool": bool, "str": str}[getattr(hints[name], "__name__", str(hints[name]))]
        assert isinstance(getattr(out, name), kind), name
    fusion, cal = e.fusion, e.calibrator
    assert out.t_s == e._t and out.speed_mps == 10.0 and out.east_m == fusion.east_m and out.north_m == fusion.north_m
    assert out.mode in set(Mode) and out.status in set(Status) and out.status != out.mode
    assert out.yaw_offset_rps == cal.drift.value and out.mount_pitch_rad == cal.mount.value
    assert out.wheel_scale == cal.scale.value and out.slope_rad == e.road.slope_rad
    assert out.validation_error_m == e.epochs.error_m and out.validation_threshold_m == e.epochs.threshold_m
    assert out.gnss_trusted is e.epochs.trusted and out.gnss_reject_reason == fusion.reason
    assert out.heading_std_rad == fusion.heading_std_rad and out.gnss_latency_s == e._gnss_latency_s()
    assert (out.yaw_offset_std_rps, out.wheel_scale_std) == fusion.calibration_std()
    assert out.standstill is False and out.reverse is False and out.faults == ""
    assert out.correction_m == math.hypot(fusion.corr_east_m, fusion.corr_north_m)
    assert out.h_std_m >= out.correction_m and out.h_std_m < 1.0

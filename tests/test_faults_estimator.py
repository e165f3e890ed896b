"""Every fault of rtkdr.faults on the real comma drive and on a short simulated drive (docs/faults.md).

For each fault: the estimator keeps running (rows continue), raises the expected flag while the
fault lasts, bounds the damage (distance from the same drive's clean run), recovers after the
fault (damage < 0.3 m and the flag gone within the stated time), and where a sensor is missing
the error estimate does not shrink. The bounds are the measured values with margin (docs/faults.md).
"""

import math

import numpy as np
import pytest

from rtkdr.eval.faults_eval import flag_mask, measure
from rtkdr.faults import Fault
from rtkdr.io.drive import load_drive
from rtkdr.replay import params_for_drive, run_drive
from rtkdr.sim import simulate, write_drive

# comma2k19: its GNSS runs 0.17 s early against CAN (the monitor's clock-offset estimate; 2.07 m -> 0.94 m rms
# with it); compensated here so that the clean run carries no clock-offset flag and a fault's flag is its own
# The bounds below were measured with the paper's fusion (3.5 blend) and are kept for it here; the default ekf
# fusion has its own measured bounds in tests/test_faults_ekf.py.
PAPER = {"fusion.method": "paper"}
COMMA_OVERRIDES = {"gnss.latency_s": -0.17, **PAPER}
COMMA_WINDOW = (25.0, 35.0)  # s from the start: the braking (27-33 s) is inside
SIM_WINDOW = (40.0, 50.0)  # parking preset: the 30 km/h street
SIM_OVERRIDES = {"route.parked_s": 5.0}  # 3.6 min instead of 6

# (fault, params, flag, least share of the window's rows flagged, max damage comma [m], max damage sim [m], max recovery [s])
# Damage bounds: the measured value (docs/faults.md) x ~1.5. A GNSS fault leaves dead reckoning alone for 10 s: its
# damage is the DR drift against the clean (GNSS-following) run, ~1.2 m on comma and 0.5 m on the simulated drive.
CASES = [
    ("gnss-off", {}, "gnss-stale", 0.8, 2.0, 1.5, 5.0),
    # comma: no receiver std, so the default single-fix std (2.5 m) sets the gate: a 10 m jump can pass it there
    ("gnss-jump", {"jump_m": 15.0}, "gnss-rejected", 0.8, 2.0, 1.5, 5.0),
    ("gnss-frozen", {}, "gnss-frozen", 0.8, 2.0, 1.5, 5.0),
    ("yaw-spike", {}, "yaw-spike", 0.9, 0.05, 0.05, 2.0),
    ("yaw-stuck", {"value_dps": 3.0}, "yaw-stuck", 0.9, 0.4, 0.2, 2.0),
    ("wheel-dropout", {}, "wheel-dropout", 0.9, 0.2, 0.25, 2.0),
    ("wheel-glitch", {}, "wheel-glitch", 0.9, 0.2, 0.05, 2.0),
    ("imu-saturation", {}, "imu-saturated", 0.9, 0.05, 0.05, 2.0),
    ("nan", {"stream": "wheels"}, "nan-input", 0.9, 0.05, 0.05, 2.0),
    # a GNSS row has ten float fields, only lat/lon nan make the fix unusable: about 6 % of the fixes
    ("nan", {"stream": "gnss"}, "nan-input", 0.2, 0.05, 0.05, 2.0),
    ("nan", {"stream": "yaw_rate"}, "nan-input", 0.9, 0.05, 0.05, 2.0),
    ("duplicates", {}, "duplicate", 0.9, 0.01, 0.01, 2.0),
    ("out-of-order", {}, "out-of-order", 0.9, 0.01, 0.01, 2.0),
    # the flag marks the two edges (the gap, then the samples dropped until time passes again)
    ("time-jump", {"stream": "yaw_rate"}, "time-jump", 0.05, 0.2, 0.05, 4.0),
]
NATURAL_FLAGS = {"gnss-rejected", "wheel-glitch"}  # raised on clean runs too (real bumps; fusion's own rejections)


@pytest.fixture(scope="module")
def comma(comma_drive):
    return comma_drive, run_drive(comma_drive, params_for_drive(comma_drive, overrides=COMMA_OVERRIDES))


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    folder = write_drive(simulate("parking", seed=0, overrides=SIM_OVERRIDES), tmp_path_factory.mktemp("sim") / "parking")
    d = load_drive(folder)
    return d, run_drive(d, params_for_drive(d, overrides=PAPER))


def _check(drive, clean, fault, flag, min_share, max_damage, max_recovery, overrides=None, recovery_flag=True):
    m = measure(drive, fault, flag, clean=clean, overrides=overrides)
    clean_rows = ((clean.track.t_s >= m.t_start_s) & (clean.track.t_s <= m.t_end_s)).sum()
    assert m.rows_in_window >= 0.7 * clean_rows, "the output must keep going"
    assert m.flagged_share > min_share, f"{flag} shown on {m.flagged_share:.0%} of the rows in the window"
    t = m.result.track.t_s
    before = t < m.t_start_s
    assert not flag_mask(m.result.track, flag)[before].any() or flag in NATURAL_FLAGS, "no flag before the fault"
    assert m.max_damage_m < max_damage, f"damage {m.max_damage_m:.3f} m"
    if recovery_flag:
        assert m.recovery_s < max_recovery, f"recovery {m.recovery_s:.1f} s"
    assert np.isfinite(m.result.track.h_std_m[np.isfinite(m.result.track.east_m)]).all()
    return m


IDS = [f"{c[0]}-{c[1].get('stream', '')}".strip("-") for c in CASES]


@pytest.mark.parametrize("name,params,flag,share,dmg_comma,dmg_sim,rec", CASES, ids=IDS)
def test_fault_on_comma(comma, name, params, flag, share, dmg_comma, dmg_sim, rec):
    d, clean = comma
    _check(d, clean, Fault(name, *COMMA_WINDOW, params), flag, share, dmg_comma, rec, COMMA_OVERRIDES)


@pytest.mark.parametrize("name,params,flag,share,dmg_comma,dmg_sim,rec", CASES, ids=IDS)
def test_fault_on_sim(sim, name, params, flag, share, dmg_comma, dmg_sim, rec):
    d, clean = sim
    # on the simulated drive validation rejects GNSS now and then without a fault (multipath-free but the gate
    # latches): the gnss-rejected flag is not a recovery criterion there, the damage is
    _check(d, clean, Fault(name, *SIM_WINDOW, params), flag, share, dmg_sim, rec, PAPER, recovery_flag=flag != "gnss-rejected")


JUMP_EXTRA_M = 0.3  # a rejected jump moves the output by less than this beyond what losing GNSS for as long does


@pytest.mark.parametrize("jump_m,bearing_deg", [(15.0, 90.0), (30.0, 0.0), (50.0, 225.0)])
def test_gnss_jump_is_not_followed(comma, sim, jump_m, bearing_deg):
    """A jump claiming RTK fixed / 2 cm: the output moves no more than with the GNSS simply off (+0.3 m)."""
    for (d, clean), win, ov in ((comma, COMMA_WINDOW, COMMA_OVERRIDES), (sim, SIM_WINDOW, PAPER)):
        off = measure(d, Fault("gnss-off", *win), None, clean=clean, overrides=ov)
        m = measure(d, Fault("gnss-jump", *win, {"jump_m": jump_m, "bearing_deg": bearing_deg}), "gnss-rejected", clean=clean, overrides=ov)
        assert m.max_damage_m < off.max_damage_m + JUMP_EXTRA_M


def test_gnss_frozen_is_an_outage(comma, sim):
    """Frozen fixes are dropped: the output is what it is without GNSS (+0.3 m)."""
    for (d, clean), win, ov in ((comma, COMMA_WINDOW, COMMA_OVERRIDES), (sim, SIM_WINDOW, PAPER)):
        off = measure(d, Fault("gnss-off", *win), None, clean=clean, overrides=ov)
        m = measure(d, Fault("gnss-frozen", *win), "gnss-frozen", clean=clean, overrides=ov)
        assert m.max_damage_m < off.max_damage_m + JUMP_EXTRA_M
        assert m.result.engine_rejections["gnss: frozen position while moving"] > 0.9 * 10 * (win[1] - win[0]) * 0.5


def test_gnss_missing_error_estimate_grows(comma, sim):
    """While GNSS is off or frozen the error estimate only grows (after the 1 s timeout)."""
    for (d, clean), win, ov in ((comma, COMMA_WINDOW, COMMA_OVERRIDES), (sim, SIM_WINDOW, PAPER)):
        for name in ("gnss-off", "gnss-frozen"):
            m = measure(d, Fault(name, *win), None, clean=clean, overrides=ov)
            tr = m.result.track
            inside = (tr.t_s > m.t_start_s + 1.5) & (tr.t_s < m.t_end_s)
            assert np.all(np.diff(tr.h_std_m[inside]) >= 0.0), name
            assert m.h_std_ok


def test_wheels_stream_stops(comma, sim):
    """The speed sensor stops for good: the engine steps on the yaw/IMU samples at the GNSS chord speed."""
    d, clean = comma
    m = measure(d, Fault("stream-stops", 25.0, 25.0, {"stream": "wheels"}), "wheels-stale", clean=clean, overrides=COMMA_OVERRIDES)
    tr = m.result.track
    after = tr.t_s > m.t_start_s + 0.5
    assert after.sum() > 0.8 * 50 * (tr.t_s[-1] - m.t_start_s - 0.5)  # bridged steps at ~50 Hz
    assert flag_mask(tr, "wheels-stale")[after].all()
    assert m.max_damage_m < 1.5  # 35 s on the GNSS chord speed: 0.95 m
    d, clean = sim
    m = measure(d, Fault("stream-stops", 40.0, 40.0, {"stream": "wheels"}), "wheels-stale", clean=clean, overrides=PAPER)
    # the parking drive stops and reverses after 40 s: the chord speed has no sign, standstill is not seen (24 m)
    assert m.max_damage_m < 30.0 and m.rows_in_window > 0


@pytest.mark.parametrize("stream,flag,bound_comma,bound_sim", [("yaw_rate", "yaw-stale", 0.3, 12.0), ("imu", "imu-stale", 0.05, 0.05),
                                                               ("gnss", "gnss-stale", 20.0, 50.0)])
def test_stream_stops(comma, sim, stream, flag, bound_comma, bound_sim):
    for (d, clean), t0, ov, bound in ((comma, 25.0, COMMA_OVERRIDES, bound_comma), (sim, 40.0, PAPER, bound_sim)):
        m = measure(d, Fault("stream-stops", t0, t0, {"stream": stream}), flag, clean=clean, overrides=ov)
        tr = m.result.track
        after = tr.t_s > m.t_start_s + 1.5
        assert flag_mask(tr, flag)[after].mean() > 0.95
        assert m.max_damage_m < bound
        if stream == "gnss":
            assert np.all(np.diff(tr.h_std_m[after]) >= 0.0)


def test_wheel_time_jump(comma, sim):
    """The wheel clock jumps 2 s forwards and back: bridged, flagged at both edges, recovered after."""
    # the jumped samples describe the car 2 s earlier: undetectable between the edges (comma brakes there: 6.6 m)
    for (d, clean), win, ov, bound in ((comma, COMMA_WINDOW, COMMA_OVERRIDES, 10.0), (sim, SIM_WINDOW, PAPER, 12.0)):
        m = measure(d, Fault("time-jump", *win), "time-jump", clean=clean, overrides=ov)
        tr = m.result.track
        fl = flag_mask(tr, "time-jump")
        assert fl[(tr.t_s > m.t_start_s) & (tr.t_s < m.t_start_s + 4.0)].any()
        assert fl[(tr.t_s > m.t_end_s) & (tr.t_s < m.t_end_s + 4.0)].any()
        assert m.max_damage_m < bound
        # the DR error the late speeds left (2.9 m on the simulated drive) is taken back by GNSS once fusion's jump
        # latch lets the correction in: 38 s there (fusion.gate_reset_s and the latch decide, not the monitor)
        assert m.recovery_s < 45.0


def test_clock_offset_flagged_on_comma(comma):
    """GNSS 0.3 s late (or early) from 10 s on: flagged once the braking and the acceleration have been seen."""
    d, clean = comma
    for off in (0.3, -0.3):
        m = measure(d, Fault("clock-offset", 10.0, 70.0, {"offset_s": off}), "clock-offset", clean=clean, overrides=COMMA_OVERRIDES)
        tr = m.result.track
        fl = flag_mask(tr, "clock-offset")
        assert not fl[tr.t_s < m.t_start_s].any()
        assert fl[tr.t_s > tr.t_s[0] + 45.0].mean() > 0.9


def test_clean_runs_carry_no_false_flags(comma, sim):
    for _, clean in (comma, sim):
        flags = {f for row in clean.track.faults for f in row.split(";") if f}
        assert not flags & {"yaw-spike", "yaw-stuck", "wheel-dropout", "imu-saturated", "duplicate", "out-of-order", "time-jump",
                            "nan-input", "gnss-frozen", "clock-offset"}, flags

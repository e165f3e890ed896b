"""Every fault of rtkdr.faults under the default fusion (ekf) on the real comma drive and a simulated drive.

The same checks as tests/test_faults_estimator.py (which keeps the paper fusion's bounds): the output keeps
going, the fault's flag is raised, the damage (distance from the same drive's clean run) is bounded, the flag
goes after the fault. Bounds: the values measured when the filter became the default, x ~1.5 (docs/faults.md).
Against the paper fusion the filter loses GNSS more gracefully (0.5 m instead of 1.2 m after 10 s, 3.3 m instead
of 13.5 m when GNSS stops for good) and corrects a DR fault more slowly (it weights single-point fixes by their
correlation time): yaw-stuck 1.1 m instead of 0.23 m.
"""

import numpy as np
import pytest
from test_faults_estimator import CASES, COMMA_WINDOW, SIM_OVERRIDES, SIM_WINDOW

from rtkdr.eval.faults_eval import flag_mask, measure
from rtkdr.faults import Fault
from rtkdr.io.drive import load_drive
from rtkdr.replay import params_for_drive, run_drive
from rtkdr.sim import simulate, write_drive

# fault id -> (max damage comma [m], max damage sim [m], max recovery [s]); measured x ~1.5
BOUNDS = {
    "gnss-off": (0.8, 0.35, 5.0),
    "gnss-jump": (1.0, 0.35, 25.0),  # the latch holds after the jump back until GNSS has been consistent again
    "gnss-frozen": (0.8, 0.35, 5.0),
    "yaw-spike": (0.02, 0.02, 2.0),
    "yaw-stuck": (1.7, 0.25, 2.0),
    "wheel-dropout": (0.65, 0.25, 2.0),
    "wheel-glitch": (0.25, 0.02, 2.0),
    "imu-saturation": (0.14, 0.02, 2.5),
    "nan-wheels": (0.02, 0.02, 2.0),
    "nan-gnss": (0.2, 0.02, 2.0),
    "nan-yaw_rate": (0.02, 0.02, 2.0),
    "duplicates": (0.02, 0.02, 2.0),
    "out-of-order": (0.09, 0.02, 2.0),
    "time-jump-yaw_rate": (0.7, 0.03, 4.0),
}
IDS = [f"{c[0]}-{c[1].get('stream', '')}".strip("-") for c in CASES]


@pytest.fixture(scope="module")
def comma(comma_drive):
    return comma_drive, run_drive(comma_drive, params_for_drive(comma_drive))


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    folder = write_drive(simulate("parking", seed=0, overrides=SIM_OVERRIDES), tmp_path_factory.mktemp("sim") / "parking")
    d = load_drive(folder)
    return d, run_drive(d, params_for_drive(d))


def test_the_default_fusion_is_the_filter(comma):
    assert comma[1].params.fusion.method == "ekf"


@pytest.mark.parametrize("name,params,flag,share,_c,_s,_r", CASES, ids=IDS)
def test_fault_under_ekf(comma, sim, name, params, flag, share, _c, _s, _r):
    fid = f"{name}-{params.get('stream', '')}".strip("-")
    dmg_comma, dmg_sim, max_rec = BOUNDS[fid]
    for (d, clean), win, bound in ((comma, COMMA_WINDOW, dmg_comma), (sim, SIM_WINDOW, dmg_sim)):
        m = measure(d, Fault(name, *win, params), flag, clean=clean)
        clean_rows = ((clean.track.t_s >= m.t_start_s) & (clean.track.t_s <= m.t_end_s)).sum()
        assert m.rows_in_window >= 0.7 * clean_rows, "the output must keep going"
        assert m.flagged_share > share, f"{flag} shown on {m.flagged_share:.0%} of the rows"
        assert m.max_damage_m < bound, f"damage {m.max_damage_m:.3f} m"
        if d is comma[0] or flag != "gnss-rejected":
            assert m.recovery_s < max_rec, f"recovery {m.recovery_s:.1f} s"
        assert np.isfinite(m.result.track.h_std_m[np.isfinite(m.result.track.east_m)]).all()


@pytest.mark.parametrize("jump_m,bearing_deg", [(15.0, 90.0), (30.0, 0.0), (50.0, 225.0)])
def test_gnss_jump_is_not_followed(comma, sim, jump_m, bearing_deg):
    """A jump claiming RTK fixed: the output moves no more than with the GNSS simply off (+0.3 m)."""
    for (d, clean), win in ((comma, COMMA_WINDOW), (sim, SIM_WINDOW)):
        off = measure(d, Fault("gnss-off", *win), None, clean=clean)
        m = measure(d, Fault("gnss-jump", *win, {"jump_m": jump_m, "bearing_deg": bearing_deg}), "gnss-rejected", clean=clean)
        assert m.max_damage_m < off.max_damage_m + 0.3


@pytest.mark.parametrize("stream,flag,bound_comma,bound_sim", [
    ("wheels", "wheels-stale", 2.0, 36.0), ("yaw_rate", "yaw-stale", 1.9, 6.0), ("imu", "imu-stale", 0.4, 0.02),
    ("gnss", "gnss-stale", 5.0, 11.0)])
def test_stream_stops_for_good(comma, sim, stream, flag, bound_comma, bound_sim):
    """A stream stops 25 s (comma) / 40 s (parking) in and never returns: flagged, the drift bounded. Without
    GNSS on the forward-only comma drive the filter's own variance (h_std^2 - correction^2: the output also
    carries the correction still being blended in) never shrinks; on the parking drive it may, correctly: a
    heading error's lateral drift cancels when the car reverses back along its path."""
    for (d, clean), t0, bound in ((comma, 25.0, bound_comma), (sim, 40.0, bound_sim)):
        m = measure(d, Fault("stream-stops", t0, t0, {"stream": stream}), flag, clean=clean)
        tr = m.result.track
        after = tr.t_s > m.t_start_s + 3.0
        assert flag_mask(tr, flag)[after].mean() > 0.95
        assert m.max_damage_m < bound, f"damage {m.max_damage_m:.3f} m"
        if stream == "gnss" and d is comma[0]:
            own = tr.h_std_m[after] ** 2 - tr.correction_m[after] ** 2
            assert np.all(np.diff(own) >= -1e-9)


def test_clock_offset_step_is_flagged(comma):
    """The GNSS clock steps 0.3 s late (or early) 10 s in: flagged once the speeds have shown it. The filter, which
    has learned comma's own -0.13 s by then, takes the step partly as a wheel-scale change and learns the rest
    slowly (docs/faults.md): the damage is bounded, not removed."""
    d, clean = comma
    for off in (0.3, -0.3):
        m = measure(d, Fault("clock-offset", 10.0, 70.0, {"offset_s": off}), "clock-offset", clean=clean)
        tr = m.result.track
        rel = tr.t_s - tr.t_s[0]
        fl = flag_mask(tr, "clock-offset")
        assert not fl[(rel > 15.0) & (rel < m.t_start_s - tr.t_s[0])].any()  # comma's own offset learned by then
        assert fl[rel > 20.0].mean() > 0.3  # the step is seen (and cleared as the latency learns it)
        assert m.max_damage_m < 12.0, f"damage {m.max_damage_m:.3f} m"


def test_clean_runs_carry_no_false_flags(comma, sim):
    """No fault flag on clean runs, except comma's clock-offset while its early clock is being learned (the flag
    is true then: 0.13 s, above monitor.max_clock_offset_s, until the latency state has it, ~8 s in)."""
    for _, clean in (comma, sim):
        tr = clean.track
        learned = tr.t_s > tr.t_s[0] + 15.0
        flags = {f for row, late in zip(tr.faults, learned) for f in row.split(";") if f and (late or f != "clock-offset")}
        assert not flags & {"yaw-spike", "yaw-stuck", "wheel-dropout", "imu-saturated", "duplicate", "out-of-order", "time-jump",
                            "nan-input", "gnss-frozen", "clock-offset"}, flags

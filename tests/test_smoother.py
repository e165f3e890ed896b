"""The RTS smoother (issue 12.3): it closes an outage's drift from both ends, is honest, and is exact where it must be."""

from __future__ import annotations

import math

import numpy as np
import pytest
from synth import make_truth, run, sensor_samples

from rtkdr.core import Engine, Params, ekf
from rtkdr.core.smoother import CHUNK, SmootherRecord, apply

OUTAGE = (200.0, 260.0)


def errors(truth, steps):
    t = np.array([s.t_s for s in steps])
    te = np.interp(t, truth.t_s, truth.east_m)
    tn = np.interp(t, truth.t_s, truth.north_m)
    err = np.hypot(np.array([s.east_m for s in steps]) - te, np.array([s.north_m for s in steps]) - tn)
    return t - truth.t_s[0], err, np.array([s.h_std_m for s in steps])


@pytest.fixture(scope="module")
def drive():
    """A winding 400 s drive at 15 m/s, a 0.3 deg/s offset learned cold, 5 Hz float fixes with 0.3 m noise, a 60 s outage."""
    truth = make_truth(400, lambda t: 15.0, lambda t: 0.05 * math.sin(t / 20.0), rate_hz=50.0)
    samples = sensor_samples(truth, yaw_offset_rps=math.radians(0.3), yaw_noise_rps=math.radians(0.05), gnss_rate_hz=5.0,
                             gnss_noise_m=0.3, gnss_std_m=0.3, gnss_fix=5, gnss_gaps=(OUTAGE,), seed=1)
    eng = Engine(Params(), smoother=True)
    steps = run(eng, samples)
    return truth, steps, apply(steps, eng.smoothed()), eng


def test_smoother_closes_the_outage_from_both_ends(drive):
    truth, fwd, smo, _ = drive
    t, e_f, _ = errors(truth, fwd)
    _, e_s, _ = errors(truth, smo)
    gap = (t > OUTAGE[0]) & (t < OUTAGE[1] + 2.0)
    assert np.max(e_f[gap]) > 1.5  # the forward filter drifts through the outage (2.0 m) ...
    assert np.max(e_s[gap]) < 0.15 * np.max(e_f[gap])  # ... the smoother does not
    moving = t > 30.0
    # measured 0.52 (0.30 / 0.57 m): these fixes' noise is white, which the float fixes' bias states take as
    # correlated (as real float errors are), so averaging them gains less than a white-noise model would
    assert np.sqrt(np.mean(e_s[moving] ** 2)) < 0.6 * np.sqrt(np.mean(e_f[moving] ** 2))


def test_smoothed_std_is_honest_and_smaller(drive):
    truth, fwd, smo, _ = drive
    t, e_s, h_s = errors(truth, smo)
    _, _, h_f = errors(truth, fwd)
    moving = t > 30.0
    assert np.mean(e_s[moving] <= 3.0 * h_s[moving]) >= 0.99
    gap = (t > OUTAGE[0]) & (t < OUTAGE[1])
    assert np.all(h_s[gap] < h_f[gap])  # both ends know the outage better than the past alone


def test_smoothed_rows_line_up_with_the_forward_rows(drive):
    _, fwd, smo, eng = drive
    assert len(smo) == len(fwd)
    assert [s.t_s for s in smo] == [s.t_s for s in fwd]
    assert [s.mode for s in smo] == [s.mode for s in fwd]
    n_init = sum(s.mode == "init" for s in fwd)
    assert len(eng.smoothed().t_s) == len(fwd) - n_init
    assert all(s.correction_m == 0.0 for s in smo[n_init:])


def test_after_the_last_update_the_smoother_is_the_filter():
    """No measurement after the last fix: the backward pass has nothing to add there (known answer: e = 0)."""
    truth = make_truth(120, lambda t: 12.0, lambda t: 0.02, rate_hz=50.0)
    samples = sensor_samples(truth, gnss_rate_hz=5.0, gnss_noise_m=0.02, gnss_std_m=0.02, gnss_gaps=((90.0, 200.0),), seed=2)
    eng = Engine(Params(), smoother=True)
    fwd = run(eng, samples)
    sm = eng.smoothed()
    tail = sm.t_s - truth.t_s[0] > 92.0
    rec = eng._record
    x = rec._x[:rec.n]
    assert tail.sum() > 1000
    np.testing.assert_allclose(sm.east_m[tail], x[tail, 0], atol=1e-9)
    np.testing.assert_allclose(sm.north_m[tail], x[tail, 1], atol=1e-9)
    assert len(fwd) > len(sm.t_s)


def test_record_memory_is_bounded_per_step():
    rec = SmootherRecord()
    p = [[float(i == j) for j in range(ekf.N_STATES)] for i in range(ekf.N_STATES)]
    x = (0.0,) * ekf.N_STATES
    for k in range(CHUNK):
        rec.predicted(0.1, 0.0, 0.02, 0.999, p, p, x, 0)
        rec.step(float(k), p, x, 0, 0.0)
    assert rec.nbytes / CHUNK <= 360  # the figure docs/algorithm.md states (no update rows here)


def test_smoother_needs_the_kalman_fusion():
    with pytest.raises(ValueError, match="fusion.method = ekf"):
        Engine(Params().with_overrides({"fusion.method": "paper"}), smoother=True)
    with pytest.raises(ValueError, match="smoother=True"):
        Engine(Params()).smoothed()


def test_cli_runs_both_fusions_and_the_smoother_on_the_bundled_drive(comma_drive_path, tmp_path):
    """rtkdr run --fusion ekf|paper and --smooth (the RTS pass: graph.smoother = rts) on the real drive; the smoothed
    track reads back and differs. (The factor graph, the default smoother: tests/test_graph_smooth.py.)"""
    from typer.testing import CliRunner

    from rtkdr.cli.main import app
    from rtkdr.io.track import read_track_csv

    runner = CliRunner()
    tracks = {}
    for name, args in {"ekf": ["--fusion", "ekf"], "paper": ["--fusion", "paper"], "smooth": ["--smooth", "--set", "graph.smoother=rts"]}.items():
        out = tmp_path / f"{name}.csv"
        r = runner.invoke(app, ["run", str(comma_drive_path), "-o", str(out), *args])
        assert r.exit_code == 0, r.output
        tracks[name] = read_track_csv(out)
    assert "smoothed: forward Kalman filter, then the RTS backward pass" in r.output
    n = len(tracks["ekf"].t_s)
    assert len(tracks["smooth"].t_s) == n == len(tracks["paper"].t_s)
    moved = np.abs(np.asarray(tracks["smooth"].lat_deg) - np.asarray(tracks["ekf"].lat_deg))
    assert np.nanmax(moved) > 1e-7  # the backward pass changed the track (1e-7 deg ~ 1 cm)
    r = runner.invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path / "x.csv"), "--fusion", "paper", "--smooth",
                                "--set", "graph.smoother=rts"])
    assert r.exit_code == 2 and "the smoother needs the Kalman fusion" in r.output and "Traceback" not in r.output

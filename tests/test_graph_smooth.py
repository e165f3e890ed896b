"""``rtkdr run --smooth`` with the factor graph (rtkdr.graph, graph.smoother = graph) end to end on the bundled real
drive: positions and std on every row, accuracy against the reference, a drive the causal filter never
initialises on, the RTS alternative, the paper's fusion, determinism."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gtsam")

from typer.testing import CliRunner  # noqa: E402

from rtkdr.cli.main import app  # noqa: E402
from rtkdr.eval.drive_eval import evaluate_drive  # noqa: E402
from rtkdr.io.track import read_track_csv  # noqa: E402
from rtkdr.replay import params_for_drive, run_drive  # noqa: E402

GRAPH_NOTE = "smoothed: factor graph (GTSAM)"
RTS_NOTE = "smoothed: forward Kalman filter, then the RTS backward pass"
# validation.min_speed_mps above any car's speed: no GPS heading forms (3.3), so the causal filter never leaves init
NO_HEADING = {"validation.min_speed_mps": 100.0}


def run(drive, overrides=None, smooth=True):
    return run_drive(drive, params_for_drive(drive, None, overrides), smooth=smooth)


def arr(track, name):
    return np.asarray(getattr(track, name), dtype=float)


def modes(track):
    return np.asarray([str(m) for m in track.mode])


@pytest.fixture(scope="module")
def causal(comma_drive):
    return run(comma_drive, smooth=False)


@pytest.fixture(scope="module")
def graph(comma_drive):
    return run(comma_drive)


@pytest.fixture(scope="module")
def graph_eval(graph, comma_drive):
    return evaluate_drive(graph.track, comma_drive)


def test_graph_track_has_a_position_and_std_on_every_row(graph, causal):
    tr = graph.track
    assert len(tr) == len(causal.track)
    np.testing.assert_array_equal(arr(tr, "t_s"), arr(causal.track, "t_s"))  # the causal run's rows, same stamps
    for name in ("lat_deg", "lon_deg", "h_std_m", "heading_deg"):
        assert np.isfinite(arr(tr, name)[1:]).all(), name  # every row the odometry record covers: after the first
    assert (arr(tr, "h_std_m")[1:] > 0).all()
    assert any(GRAPH_NOTE in n for n in graph.notes)
    assert not any(RTS_NOTE in n for n in graph.notes)
    # the causal run's init rows (180 measured) are filled too; only the first row keeps init
    assert (modes(causal.track) == "init").sum() > 100
    assert (modes(tr)[1:] != "init").all()


def test_graph_track_against_the_reference(graph_eval):
    ev = graph_eval
    # measured: lateral mean 0.381 m, the drive's GNSS-only 0.387 m (the causal EKF 0.354)
    assert ev.fused.lateral.mean_m < ev.rtk_only.lateral.mean_m + 0.05
    assert ev.fused_common.lateral.mean_m < ev.baseline_common.lateral.mean_m + 0.05
    # measured 1.0: the std covers the error
    assert ev.fused.within_3sigma >= 0.95
    # this drive's fixes lag the car (GNSS-only horizontal mean 2.07 m, mostly along track); the graph estimates the
    # latency: measured horizontal mean 0.53 m, max 0.89 m
    assert ev.rtk_only.horizontal.mean_m > 1.5
    assert ev.fused.horizontal.mean_m < 0.8
    assert ev.fused.horizontal.max_m < 1.5
    assert ev.fused.coverage > 0.99  # measured 0.998


def test_cli_smooth_writes_the_graph_track(comma_drive_path, graph, tmp_path):
    out = tmp_path / "smooth.csv"
    r = CliRunner().invoke(app, ["run", str(comma_drive_path), "-o", str(out), "--smooth"])
    assert r.exit_code == 0, r.output
    assert "factor graph" in r.output
    tr = read_track_csv(out)
    assert len(tr.t_s) == len(graph.track)
    lat, h = arr(tr, "lat_deg"), arr(tr, "h_std_m")
    assert np.isfinite(lat[1:]).all() and np.isfinite(h[1:]).all()
    # the CLI's track is the library's (to the CSV's precision: 1e-8 deg ~ 1 mm)
    np.testing.assert_allclose(lat, arr(graph.track, "lat_deg"), rtol=0, atol=1e-8)
    np.testing.assert_allclose(arr(tr, "lon_deg"), arr(graph.track, "lon_deg"), rtol=0, atol=1e-8)
    np.testing.assert_allclose(h, arr(graph.track, "h_std_m"), rtol=1e-4, atol=1e-4)


def test_a_drive_the_causal_filter_never_initialises_on_still_gets_a_smoothed_track(comma_drive):
    """"A state the estimator cannot leave": without a GPS heading the causal run stays in init for the whole drive
    (no heading, raw fixes as positions); the graph needs no heading to start and gives a full fused track."""
    before = run(comma_drive, NO_HEADING, smooth=False).track
    assert (modes(before) == "init").mean() == 1.0  # measured: all 4974 rows
    assert not np.isfinite(arr(before, "heading_deg")).any()
    after = run(comma_drive, NO_HEADING)
    tr = after.track
    assert any(GRAPH_NOTE in n for n in after.notes)
    assert np.isfinite(arr(tr, "lat_deg")).mean() >= 0.99  # measured: every row after the first
    assert np.isfinite(arr(tr, "heading_deg")).mean() >= 0.99
    assert (modes(tr) != "init").mean() >= 0.99
    ev = evaluate_drive(tr, comma_drive)
    # measured: horizontal mean 0.51 m, max 0.86 m (the causal init rows: the lagging fixes, mean 2.06 m);
    # lateral mean 0.379 m (GNSS-only 0.387 m)
    assert ev.fused.coverage > 0.99
    assert ev.fused.horizontal.mean_m < 0.8
    assert ev.fused.horizontal.max_m < 1.5
    assert ev.fused.lateral.mean_m < ev.rtk_only.lateral.mean_m + 0.05
    assert ev.fused.within_3sigma >= 0.95  # measured 1.0


def test_rts_smoother_is_still_there(comma_drive, causal, graph):
    rts = run(comma_drive, {"graph.smoother": "rts"})
    assert any(RTS_NOTE in n for n in rts.notes)
    assert not any(GRAPH_NOTE in n for n in rts.notes)
    tr = rts.track
    # the RTS pass smooths the causal rows and leaves its init rows as they were (the graph fills them)
    np.testing.assert_array_equal(modes(tr), modes(causal.track))
    moved = np.abs(arr(tr, "lat_deg") - arr(causal.track, "lat_deg"))
    assert np.nanmax(moved) > 1e-7  # the backward pass changed the track (1e-7 deg ~ 1 cm)
    assert np.nanmax(np.abs(arr(tr, "lat_deg") - arr(graph.track, "lat_deg"))) > 1e-7  # not the graph's track
    # measured lateral mean 0.294 m (the graph 0.381, the causal EKF 0.354)
    assert evaluate_drive(tr, comma_drive).fused.lateral.mean_m < 0.35


def test_smooth_with_the_paper_fusion_uses_the_graph(comma_drive_path, tmp_path):
    out = tmp_path / "paper.csv"
    runner = CliRunner()
    r = runner.invoke(app, ["run", str(comma_drive_path), "-o", str(out), "--smooth", "--fusion", "paper"])
    assert r.exit_code == 0, r.output
    assert "factor graph" in r.output
    tr = read_track_csv(out)
    assert np.isfinite(arr(tr, "lat_deg")[1:]).all() and np.isfinite(arr(tr, "h_std_m")[1:]).all()
    # the RTS pass still needs the Kalman fusion: one clear line, exit 2
    r = runner.invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path / "rts.csv"), "--smooth", "--fusion", "paper",
                            "--set", "graph.smoother=rts"])
    assert r.exit_code == 2, r.output
    assert "Kalman fusion" in r.output
    assert "Traceback" not in r.output


def test_paper_fusion_smoothed_against_the_reference(comma_drive):
    res = run(comma_drive, {"fusion.method": "paper"})
    assert any(GRAPH_NOTE in n for n in res.notes)
    ev = evaluate_drive(res.track, comma_drive)
    # measured: lateral mean 0.379 m (GNSS-only 0.387), horizontal mean 0.51 m (the paper's causal blend 2.04 m), 3 sigma 1.0
    assert ev.fused.lateral.mean_m < ev.rtk_only.lateral.mean_m + 0.05
    assert ev.fused.horizontal.mean_m < 0.8
    assert ev.fused.within_3sigma >= 0.95


def test_two_smooth_runs_give_identical_tracks(comma_drive, graph):
    again = run(comma_drive).track
    for name in ("t_s", "lat_deg", "lon_deg", "h_std_m", "heading_deg", "heading_std_rad", "yaw_offset_rps", "wheel_scale"):
        np.testing.assert_array_equal(arr(again, name), arr(graph.track, name), err_msg=name)
    np.testing.assert_array_equal(modes(again), modes(graph.track))


def test_an_urban_canyon_the_causal_filter_never_initialises_on_is_smoothed(tmp_path_factory):
    """The same invariant on a hard drive: simulated urban canyon (seed 1), single-point fixes at 5 Hz with multipath
    bursts and a 500 m tunnel, CAN wheels and yaw rate, no IMU; no GPS heading, so the causal run is init throughout
    and has no position in the tunnel."""
    from rtkdr.io.drive import load_drive
    from rtkdr.sim import simulate, write_drive

    sim = simulate("urban-canyon", seed=1, gnss_profile="single-5hz", vehicle_profile="can-5hz-noimu")
    drive = load_drive(write_drive(sim, tmp_path_factory.mktemp("urban") / "drive"))
    before = run(drive, NO_HEADING, smooth=False).track
    assert (modes(before) == "init").mean() == 1.0  # measured: all 3190 rows, positions on 95.2 % (the fixes)
    after = run(drive, NO_HEADING)
    tr = after.track
    assert np.isfinite(arr(tr, "lat_deg")).mean() >= 0.99  # measured 1.0: through the tunnel too
    assert (modes(tr) != "init").mean() >= 0.99
    ev = evaluate_drive(tr, drive)
    # measured: horizontal mean 6.54 m, max 19.2 m, lateral mean 4.76 m; the fixes alone 10.19 m, 55.9 m, 8.60 m
    assert ev.fused.coverage > 0.99
    assert ev.fused.horizontal.mean_m < 0.85 * ev.rtk_only.horizontal.mean_m
    assert ev.fused.horizontal.mean_m < 8.5
    assert ev.fused.horizontal.max_m < 30.0
    assert ev.fused.lateral.mean_m < 0.75 * ev.rtk_only.lateral.mean_m
    assert ev.fused.within_3sigma >= 0.8  # measured 0.90 (multipath a local majority: the std does not cover all of it)

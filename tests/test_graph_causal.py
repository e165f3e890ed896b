"""``fusion.method = graph``: the causal fixed-lag factor graph (rtkdr.graph.causal) on the bundled real drive --
it starts, never stays in init while the fixes carry a heading, beats the fixes -- and its
start (the DR laid onto the fixes) and per-segment preintegration against known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("gtsam")

from rtkdr.eval.drive_eval import evaluate_drive  # noqa: E402
from rtkdr.graph.fixed_lag import segment  # noqa: E402
from rtkdr.graph.preintegration import OdometryRecord, dead_reckon, preintegrate  # noqa: E402
from rtkdr.graph.start import start_pose  # noqa: E402
from rtkdr.replay import params_for_drive, run_drive  # noqa: E402

GRAPH = {"fusion.method": "graph"}
# validation.min_speed_mps above any car's speed: no GPS heading forms (3.3), so the Kalman filter never leaves init
NO_HEADING = {**GRAPH, "validation.min_speed_mps": 100.0}


def run(drive, overrides):
    return run_drive(drive, params_for_drive(drive, None, overrides))


@pytest.fixture(scope="module")
def graph(comma_drive):
    return run(comma_drive, GRAPH)


def test_graph_starts_and_every_row_after_has_a_position_and_std(graph):
    tr = graph.track
    mode = np.asarray([str(m) for m in tr.mode])
    started = np.flatnonzero(mode != "init")
    assert len(started) and started[0] < 0.1 * len(mode)  # within the first tenth of a 60 s drive
    first = started[0]
    for name in ("lat_deg", "lon_deg", "h_std_m", "heading_deg"):
        assert np.isfinite(np.asarray(getattr(tr, name), dtype=float)[first:]).all(), name
    assert any("causal factor graph (GTSAM iSAM2" in n for n in graph.notes)


def test_graph_beats_the_fixes_on_the_real_drive(graph, comma_drive):
    ev = evaluate_drive(graph.track, comma_drive)
    # the independent evaluator: the fixes alone 0.387 m lateral mean, the EKF 0.354, the graph 0.337
    assert ev.fused.lateral.mean_m < ev.rtk_only.lateral.mean_m - 0.02
    assert ev.fused.within_3sigma >= 0.95  # h_std honest


def test_graph_starts_where_the_kalman_filter_never_does(comma_drive):
    """The invariant of issue 25: a drive with fixes and motion never stays in init. With no GPS heading the
    Kalman filter waits for ever; the graph lays the DR onto the fixes and starts."""
    ekf = run(comma_drive, {"validation.min_speed_mps": 100.0})
    assert {str(m) for m in ekf.track.mode} == {"init"}
    got = run(comma_drive, NO_HEADING)
    mode = np.asarray([str(m) for m in got.track.mode])
    assert (mode[len(mode) // 5:] != "init").all()
    ev = evaluate_drive(got.track, comma_drive)
    assert ev.fused.lateral.mean_m < ev.rtk_only.lateral.mean_m + 0.05  # no front end here: every fix is used


def test_segment_preintegration_is_the_batch_one():
    rng = np.random.default_rng(3)
    rows = [(0.01 * k, 0.01, 0.15 + 0.01 * rng.standard_normal(), 0.002 + 0.001 * rng.standard_normal(), 0.01, 0.0)
            for k in range(1, 41)]
    rec = OdometryRecord.from_rows([(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), *rows])
    batch = preintegrate(dead_reckon(rec, 0.001), rec, np.array([0, 10, 40]))
    # the batch's second segment from node step 10: its rows are 11..40
    one = segment(rows[10:], 0.001)
    np.testing.assert_allclose(one.delta[0], batch.delta[1], atol=1e-12)
    np.testing.assert_allclose(one.d_delta_d_offset[0], batch.d_delta_d_offset[1], atol=1e-12)


@pytest.mark.parametrize("phi", [0.0, 0.7, -2.5])
def test_start_pose_recovers_the_rotation_and_the_pose_now(phi):
    rng = np.random.default_rng(1)
    dr = np.column_stack([np.linspace(0, 200, 50), 5 * np.sin(np.linspace(0, 3, 50))])
    c, s = math.cos(phi), math.sin(phi)
    t = np.array([1000.0, -500.0])
    fixes = dr @ np.array([[c, -s], [s, c]]).T + t + 0.5 * rng.standard_normal(dr.shape)
    got = start_pose(dr, fixes, np.full(50, 0.5), (200.0, 0.0, 0.1), math.radians(5.0))
    assert got is not None
    assert abs(got.pose[2] - (0.1 + phi)) < 3 * got.sigmas[2] + 1e-9
    want = np.array([[c, -s], [s, c]]) @ np.array([200.0, 0.0]) + t
    assert math.hypot(got.pose[0] - want[0], got.pose[1] - want[1]) < 3 * got.sigmas[0]
    assert got.sigmas[2] < math.radians(0.5)


def test_start_pose_waits_while_the_path_is_short_against_the_scatter():
    dr = np.column_stack([np.linspace(0, 5, 10), np.zeros(10)])
    assert start_pose(dr, dr, np.full(10, 16.0), (5.0, 0.0, 0.0), math.radians(5.0)) is None

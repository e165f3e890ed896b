"""The GNSS velocity factors (rtkdr.graph.factors.gnss_velocity): known answers, GTSAM linearisation, and the
course and speed used on the bundled real drive (its u-blox gives RMC course and speed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

gtsam = pytest.importorskip("gtsam")

from rtkdr.graph.factors.gnss_velocity import course_factor, course_residual, speed_factor, speed_residual  # noqa: E402


def test_course_residual_known_answers():
    # straight ahead: the antenna's course is the heading, whatever the lever arm
    r, d = course_residual(0.3, 0.3, 10.0, 0.0, (1.5, 0.4))
    assert abs(r) < 1e-15 and d == 1.0
    # turning left at 0.2 rad/s, antenna 1.5 m ahead: it moves 0.3 m/s to the left of a 10 m/s heading
    r, _ = course_residual(0.0, 0.0, 10.0, 0.2, (1.5, 0.0))
    assert r == pytest.approx(math.atan2(0.3, 10.0), abs=1e-15)
    # the residual wraps: a heading just below pi against a course just above -pi
    r, _ = course_residual(math.pi - 0.01, -math.pi + 0.01, 5.0, 0.0, (0.0, 0.0))
    assert r == pytest.approx(-0.02, abs=1e-12)


def test_speed_residual_known_answer():
    assert speed_residual(1.02, 10.0, 10.1) == pytest.approx((0.1, 10.0), abs=1e-12)


def test_the_factors_linearise_on_their_keys():
    v = gtsam.Values()
    v.insert(1, gtsam.Pose2(3.0, -2.0, 0.7))
    v.insert(2, np.array([0.001, 1.03]))
    f = course_factor(gtsam, 1, 0.65, 12.0, 0.1, (1.2, -0.3), 0.01, None)
    a, b = f.linearize(v).jacobian()
    expected = course_residual(0.7, 0.65, 12.0, 0.1, (1.2, -0.3))[0]
    np.testing.assert_allclose(f.unwhitenedError(v), [expected], atol=1e-15)
    np.testing.assert_allclose(a, [[0.0, 0.0, 100.0]], atol=1e-12)  # only the heading, whitened by 1 / 0.01
    g = speed_factor(gtsam, 2, 9.5, 9.9, 0.1, None)
    a, b = g.linearize(v).jacobian()
    np.testing.assert_allclose(g.unwhitenedError(v), [1.03 * 9.5 - 9.9], atol=1e-12)
    np.testing.assert_allclose(a, [[0.0, 95.0]], atol=1e-9)  # d/d scale = raw speed, whitened by 1 / 0.1


def test_the_bundled_drive_uses_its_receivers_course_and_speed(comma_drive):
    """The comma2k19 u-blox reports course and speed on every fix: each becomes a factor, and the smoothed
    track's lateral max falls (measured: 0.59 m without the velocity factors, 0.46 m with; the fixes 0.54 m)."""
    from rtkdr.eval import evaluate_drive
    from rtkdr.replay import run_drive

    res = run_drive(comma_drive, smooth=True)
    note = next(n for n in res.notes if "factor graph" in n)
    assert "579 with course and speed" in note, note
    ev = evaluate_drive(res.track, comma_drive)
    assert ev.fused.lateral.max_m < 0.52
    assert ev.fused.lateral.mean_m < ev.rtk_only.lateral.mean_m
    assert ev.fused.within_3sigma >= 0.95

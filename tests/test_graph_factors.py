"""The factor graph's parts (rtkdr.graph): every factor's Jacobians against finite differences, the GTSAM wrappers'
body-frame tangent, preintegration's known answers, the start, the robust scheme and the fixes' std convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

gtsam = pytest.importorskip("gtsam")

from rtkdr.core import Params  # noqa: E402
from rtkdr.core.types import GnssFix, GnssPosition  # noqa: E402
from rtkdr.graph.factors import pose2_tangent  # noqa: E402
from rtkdr.graph.factors.gnss_bias import gauss_markov_factor, gauss_markov_residual  # noqa: E402
from rtkdr.graph.factors.gnss_position import (  # noqa: E402
    gnss_position_factor, gnss_position_residual, gnss_position_residuals,
)
from rtkdr.graph.factors.odometry import odometry_factor, odometry_residual  # noqa: E402
from rtkdr.graph.fixes import fix_arrays  # noqa: E402
from rtkdr.graph.initial import rigid_fit, initial_poses  # noqa: E402
from rtkdr.graph.preintegration import (  # noqa: E402
    HEADING_FLOOR_RAD, POSITION_FLOOR_M, OdometryRecord, along_steps, dead_reckon, node_steps, preintegrate,
    segment_sigmas,
)
from rtkdr.graph.robust import conflict_m, gm_weights, gnc_schedule, variance_factors  # noqa: E402

H = 1e-6  # finite-difference step: central differences err by ~h^2 f''' (1e-12) plus rounding ~1e-16 |f| / h (1e-8)
TOL = dict(rtol=1e-6, atol=1e-6)


def wrap(a):
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def num_jac(f, x0, h=H):
    """Central differences of f (R^n -> R^m) at x0: (m, n)."""
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for k in range(len(x0)):
        e = np.zeros_like(x0)
        e[k] = h
        cols.append((np.asarray(f(x0 + e)) - np.asarray(f(x0 - e))) / (2.0 * h))
    return np.column_stack(cols)


def rand_pose(rng, yaw=None):
    return (float(rng.uniform(-200, 200)), float(rng.uniform(-200, 200)),
            float(rng.uniform(-math.pi, math.pi) if yaw is None else yaw))


# ---------------------------------------------------------------- pure residuals vs finite differences (world frame)
ODO_CASES = [(seed, None, None) for seed in range(5)] + [
    (10, math.pi - 1e-3, -math.pi + 2e-3),  # node i just below +pi, node j just above -pi: the heading error wraps
    (11, -math.pi + 1e-3, math.pi - 2e-3),
    (12, math.pi - 1e-4, math.pi - 1e-4),
]


def odo_args(seed, yaw_i, yaw_j):
    rng = np.random.default_rng(seed)
    pi, pj = rand_pose(rng, yaw_i), rand_pose(rng, yaw_j)
    bias = (float(rng.normal(0, 0.01)), float(rng.uniform(0.95, 1.05)))
    delta = tuple(rng.normal(0, [5.0, 1.0, 0.3]))
    jac = tuple(rng.normal(0, [3.0, 8.0, 2.0]))
    return pi, pj, bias, delta, jac, float(rng.normal(0, 0.005))


@pytest.mark.parametrize("seed,yaw_i,yaw_j", ODO_CASES)
def test_odometry_jacobians_match_finite_differences(seed, yaw_i, yaw_j):
    pi, pj, bias, delta, jac, o0 = odo_args(seed, yaw_i, yaw_j)
    r, (h_i, h_j, h_b) = odometry_residual(pi, pj, bias, delta, jac, o0)
    assert abs(r[2]) < math.pi  # the heading error is wrapped
    np.testing.assert_allclose(h_i, num_jac(lambda x: odometry_residual(tuple(x), pj, bias, delta, jac, o0)[0], pi), **TOL)
    np.testing.assert_allclose(h_j, num_jac(lambda x: odometry_residual(pi, tuple(x), bias, delta, jac, o0)[0], pj), **TOL)
    np.testing.assert_allclose(h_b, num_jac(lambda x: odometry_residual(pi, pj, tuple(x), delta, jac, o0)[0], bias), **TOL)
    # in GTSAM's tangent: the world Jacobians times pose2_tangent, the residual and the bias block unchanged
    r_t, (t_i, t_j, t_b) = odometry_residual(pi, pj, bias, delta, jac, o0, tangent=True)
    np.testing.assert_array_equal(r_t, r)
    np.testing.assert_allclose(t_i, h_i @ pose2_tangent(pi[2]), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(t_j, h_j @ pose2_tangent(pj[2]), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(t_b, h_b)


def test_odometry_residual_known_answer_across_the_wrap():
    """Node i at yaw pi - 0.01 drives 10 m straight ahead and turns left by 0.02 rad: node j at yaw -pi + 0.01."""
    ti = math.pi - 0.01
    pi = (5.0, -3.0, ti)
    pj = (5.0 + 10.0 * math.cos(ti), -3.0 + 10.0 * math.sin(ti), -math.pi + 0.01)
    r, _ = odometry_residual(pi, pj, (0.0, 1.0), (10.0, 0.0, 0.02), (0.0, 0.0, 0.0), 0.0)
    np.testing.assert_allclose(r, [0.0, 0.0, 0.0], atol=1e-12)
    # a wheel scale of 1.1 predicts 11 m: 1 m short along; an offset 0.01 rad/s above o0 with d(dtheta)/do = -2 s
    # predicts 0.02 rad less turn (none): the heading error is +0.02
    r, _ = odometry_residual(pi, pj, (0.01, 1.1), (10.0, 0.0, 0.02), (0.0, 0.0, -2.0), 0.0)
    np.testing.assert_allclose(r, [-1.0, 0.0, 0.02], atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_gnss_position_jacobians_match_finite_differences(seed):
    rng = np.random.default_rng(100 + seed)
    pose = rand_pose(rng, math.pi - 1e-3 if seed == 5 else None)
    bias = tuple(rng.normal(0, 1.0, 2))
    lat = float(rng.uniform(-0.2, 0.3))
    fix = tuple(rng.uniform(-200, 200, 2))
    lever = tuple(rng.normal(0, 1.0, 2))
    speed, dt = float(rng.uniform(0, 30)), float(rng.uniform(0, 0.2))
    r, (h_p, h_g, h_l) = gnss_position_residual(pose, bias, lat, fix, lever, speed, dt)
    np.testing.assert_allclose(h_p, num_jac(lambda x: gnss_position_residual(tuple(x), bias, lat, fix, lever, speed, dt)[0], pose), **TOL)
    np.testing.assert_allclose(h_g, num_jac(lambda x: gnss_position_residual(pose, tuple(x), lat, fix, lever, speed, dt)[0], bias), **TOL)
    np.testing.assert_allclose(h_l, num_jac(lambda x: gnss_position_residual(pose, bias, x[0], fix, lever, speed, dt)[0], [lat]), **TOL)
    r_t, (t_p, t_g, t_l) = gnss_position_residual(pose, bias, lat, fix, lever, speed, dt, tangent=True)
    np.testing.assert_array_equal(r_t, r)
    np.testing.assert_allclose(t_p, h_p @ pose2_tangent(pose[2]), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(t_g, h_g)
    np.testing.assert_array_equal(t_l, h_l)


def test_gnss_position_residual_known_answer():
    """Heading north at 20 m/s, antenna 1.5 m ahead, node 0.05 s after the fix, latency 0.1 s, bias (0.3, -0.2):
    the antenna was 1.5 - 20 x 0.15 = -1.5 m north of the node, plus the bias."""
    r, _ = gnss_position_residual((10.0, 20.0, math.pi / 2), (0.3, -0.2), 0.1, (10.0, 18.5), (1.5, 0.0), 20.0, 0.05)
    np.testing.assert_allclose(r, [0.3, -0.2], atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_gauss_markov_jacobians_match_finite_differences(seed):
    rng = np.random.default_rng(200 + seed)
    gi, gj, phi = rng.normal(0, 2, 2), rng.normal(0, 2, 2), float(rng.uniform(0.5, 1.0))
    r, (h_i, h_j) = gauss_markov_residual(gi, gj, phi)
    np.testing.assert_allclose(r, gj - phi * gi, atol=1e-15)
    np.testing.assert_allclose(h_i, num_jac(lambda x: gauss_markov_residual(x, gj, phi)[0], gi), **TOL)
    np.testing.assert_allclose(h_j, num_jac(lambda x: gauss_markov_residual(gi, x, phi)[0], gj), **TOL)


@pytest.mark.parametrize("seed", range(5))
def test_vectorised_gnss_residuals_equal_the_scalar_ones(seed):
    rng = np.random.default_rng(300 + seed)
    n = 50
    pose = np.column_stack([rng.uniform(-500, 500, n), rng.uniform(-500, 500, n), rng.uniform(-math.pi, math.pi, n)])
    bias, fix = rng.normal(0, 2, (n, 2)), rng.uniform(-500, 500, (n, 2))
    speed, dt = rng.uniform(0, 30, n), rng.uniform(-0.1, 0.3, n)
    lever, lat = (1.2, -0.4), 0.08
    got = gnss_position_residuals(pose, bias, lat, fix, lever, speed, dt)
    want = np.array([gnss_position_residual(tuple(pose[i]), tuple(bias[i]), lat, tuple(fix[i]), lever, speed[i], dt[i])[0]
                     for i in range(n)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)


# ---------------------------------------------------------------- GTSAM wrappers: body-frame tangent (pose2_tangent)
def test_pose2_tangent_is_the_derivative_of_retract():
    for yaw in (0.0, 0.7, -2.5, math.pi - 1e-4):
        p0 = gtsam.Pose2(3.0, -4.0, yaw)

        def world(xi):
            p = p0.retract(np.asarray(xi))
            return np.array([p.x(), p.y(), p0.theta() + wrap(p.theta() - p0.theta())])

        np.testing.assert_allclose(pose2_tangent(yaw), num_jac(world, np.zeros(3)), **TOL)


def check_linearized(factor, values, keys, dims, sigmas):
    """factor.linearize's whitened Jacobian blocks = numerical derivatives of the unwhitened error / sigmas, each
    key perturbed in its own tangent (a Pose2 through retract: GTSAM's body frame; a vector additively)."""
    a, b = factor.linearize(values).jacobian()
    np.testing.assert_allclose(b, -factor.unwhitenedError(values) / sigmas, rtol=1e-9, atol=1e-12)
    col = 0
    for key, dim in zip(keys, dims):
        def err(xi, key=key):
            v = gtsam.Values(values)
            if dim == 3:
                v.update(key, values.atPose2(key).retract(np.asarray(xi)))
            else:
                v.update(key, values.atVector(key) + np.asarray(xi))
            e = factor.unwhitenedError(v)
            e0 = factor.unwhitenedError(values)
            return e0 + wrap(e - e0)  # a heading error perturbed across the wrap stays continuous

        np.testing.assert_allclose(a[:, col:col + dim], num_jac(err, np.zeros(dim)) / sigmas[:, None], **TOL)
        col += dim
    assert col == a.shape[1]


@pytest.mark.parametrize("seed,yaw_i,yaw_j", ODO_CASES)
def test_odometry_factor_linearizes_in_the_body_tangent(seed, yaw_i, yaw_j):
    pi, pj, bias, delta, jac, o0 = odo_args(seed, yaw_i, yaw_j)
    sigmas = np.array([0.05, 0.1, 0.002])
    f = odometry_factor(gtsam, 1, 2, 3, delta, jac, o0, sigmas)
    v = gtsam.Values()
    v.insert(1, gtsam.Pose2(*pi))
    v.insert(2, gtsam.Pose2(*pj))
    v.insert(3, np.array(bias))
    np.testing.assert_allclose(f.unwhitenedError(v), odometry_residual(pi, pj, bias, delta, jac, o0)[0], atol=1e-12)
    check_linearized(f, v, [1, 2, 3], [3, 3, 2], sigmas)


@pytest.mark.parametrize("seed", range(5))
def test_gnss_position_factor_linearizes_in_the_body_tangent(seed):
    rng = np.random.default_rng(400 + seed)
    pose = rand_pose(rng)
    fix = tuple(rng.uniform(-200, 200, 2))
    sigmas = rng.uniform(0.3, 3.0, 2)
    f = gnss_position_factor(gtsam, 1, 2, 3, fix, sigmas, (1.3, -0.3), float(rng.uniform(0, 30)), 0.07, None)
    v = gtsam.Values()
    v.insert(1, gtsam.Pose2(*pose))
    v.insert(2, rng.normal(0, 1, 2))
    v.insert(3, np.array([0.05]))
    check_linearized(f, v, [1, 2, 3], [3, 2, 1], sigmas)


def test_gauss_markov_factor_linearizes_and_has_the_stationary_noise():
    dt, tau, sigma = 2.0, 30.0, 1.5
    f = gauss_markov_factor(gtsam, 1, 2, dt, tau, sigma)
    phi = math.exp(-dt / tau)
    v = gtsam.Values()
    v.insert(1, np.array([1.0, -2.0]))
    v.insert(2, np.array([0.4, 0.7]))
    np.testing.assert_allclose(f.unwhitenedError(v), np.array([0.4, 0.7]) - phi * np.array([1.0, -2.0]), atol=1e-15)
    check_linearized(f, v, [1, 2], [2, 2], np.full(2, sigma * math.sqrt(1.0 - phi * phi)))


# ---------------------------------------------------------------- preintegration
def record(dist, yaw_int, turn, dt=0.1, t0=100.0, still=None):
    k = len(dist)
    rows = [(t0 + dt * (i + 1), dt, dist[i], yaw_int[i], turn[i], 0.0 if still is None else float(still[i])) for i in range(k)]
    return OdometryRecord.from_rows(rows)


def test_straight_drive_known_answer():
    """10 m/s at 0.1 s steps, zero yaw rate: a segment of n steps is n m straight ahead; an offset above o0 turns
    the car right by (turning time) per rad/s, moving it -d tau n^2 / 2 per rad/s sideways, nothing along."""
    k = 100
    rec = record(np.full(k, 1.0), np.zeros(k), np.full(k, 0.1))
    dr = dead_reckon(rec, 0.0)
    nodes = np.array([0, 10, 30, 99])
    pre = preintegrate(dr, rec, nodes)
    n = np.diff(nodes)
    np.testing.assert_allclose(pre.delta, np.column_stack([n * 1.0, np.zeros(3), np.zeros(3)]), atol=1e-12)
    np.testing.assert_allclose(pre.d_delta_d_offset[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(pre.d_delta_d_offset[:, 1], -1.0 * 0.1 * n ** 2 / 2.0, rtol=1e-12)
    np.testing.assert_allclose(pre.d_delta_d_offset[:, 2], -0.1 * n, rtol=1e-12)
    np.testing.assert_allclose(pre.turn_s, 0.1 * n, rtol=1e-12)
    np.testing.assert_allclose(pre.dist_m, n * 1.0, rtol=1e-12)
    np.testing.assert_allclose(pre.duration_s, 0.1 * n, rtol=1e-12)


@pytest.mark.parametrize("omega,dt", [(0.2, 0.01), (-0.5, 0.02), (0.05, 0.1)])
def test_constant_yaw_rate_is_an_arc(omega, dt):
    """v = 12 m/s, yaw rate omega: each segment's motion is the chord of a circle of radius v / omega. The
    mid-step rule moves each step d along its chord's exact direction, so the only error is the chord length:
    d vs 2 R sin(omega dt / 2), a factor x / sin x (x = omega dt / 2), ~ (omega dt)^2 / 24 relative."""
    v, k = 12.0, 400
    o0 = 0.003  # integrated at an offset: the raw yaw integral includes it
    rec = record(np.full(k, v * dt), np.full(k, (omega + o0) * dt), np.full(k, dt), dt=dt)
    dr = dead_reckon(rec, o0)
    nodes = np.array([0, 37, 150, 151, 399])
    pre = preintegrate(dr, rec, nodes)
    big_t = np.diff(nodes) * dt
    radius = v / omega
    exact = np.column_stack([radius * np.sin(omega * big_t), radius * (1.0 - np.cos(omega * big_t))])
    np.testing.assert_allclose(pre.delta[:, 2], omega * big_t, rtol=1e-10, atol=1e-13)
    chord = np.hypot(*exact.T)
    err = np.hypot(*(pre.delta[:, :2] - exact).T)
    assert np.all(err <= 1.5 * chord * (omega * dt) ** 2 / 24.0 + 1e-12)
    x = omega * dt / 2.0
    np.testing.assert_allclose(pre.delta[:, :2], exact * (x / math.sin(x)), rtol=1e-9, atol=1e-12)


def curvy_record(seed, k=300):
    rng = np.random.default_rng(seed)
    dt = 0.05
    speed = np.abs(8.0 + np.cumsum(rng.normal(0, 0.3, k)))
    speed[100:130] = 0.0  # a stop
    turn = np.full(k, dt)
    turn[100:130] = 0.0  # no heading advances at rest ...
    turn[200:210] = 0.02  # ... and the yaw rate fresh for part of a step
    yaw = (0.2 * np.sin(np.arange(k) / 25.0) + 0.01) * dt + rng.normal(0, 1e-4, k)
    still = speed == 0.0
    return record(speed * dt, yaw, turn, dt=dt, still=still)


@pytest.mark.parametrize("seed", range(3))
def test_offset_jacobian_matches_a_finite_difference_of_dead_reckoning(seed):
    rec = curvy_record(seed)
    nodes = np.array([0, 7, 50, 99, 115, 140, 205, 260, 299])
    o0, eps = 0.004, 1e-6
    pre = preintegrate(dead_reckon(rec, o0), rec, nodes)
    plus = preintegrate(dead_reckon(rec, o0 + eps), rec, nodes).delta
    minus = preintegrate(dead_reckon(rec, o0 - eps), rec, nodes).delta
    np.testing.assert_allclose(pre.d_delta_d_offset, (plus - minus) / (2.0 * eps), rtol=1e-6, atol=1e-6)


def test_standstill_rows_add_no_heading():
    rec = curvy_record(0)
    dr = dead_reckon(rec, 0.0)
    assert np.any(rec.yaw_int_rad[100:130] != 0.0)  # the sensor reads something at rest (noise, its offset) ...
    np.testing.assert_array_equal(dr.theta_rad[100:130], dr.theta_rad[99])  # ... the heading does not move
    pre = preintegrate(dr, rec, np.array([0, 100, 129, 299]))
    np.testing.assert_allclose(pre.delta[1], 0.0, atol=1e-12)  # at rest: no motion, no turn
    np.testing.assert_allclose(pre.d_delta_d_offset[1], 0.0, atol=1e-12)  # nor any dependence on the offset
    assert pre.turn_s[1] == 0.0


def test_node_steps_places_nodes_at_fixes_and_the_spacing():
    dt, k, t0 = 0.125, 41, 100.0  # binary-exact times: steps at 100.125 .. 105.125
    t = t0 + dt * (np.arange(k) + 1)
    fixes = np.array([99.0, 100.3, 101.5, 103.0625, 104.9, 106.0])
    nodes, fix_node = node_steps(t, fixes, 1.0, 0.5)
    grid = [0, 8, 16, 24, 32, 40]  # first steps at/after t[0] + 1, 2, 3, 4, 5 s
    at_fix = [2, 11, 24, 39]  # 100.375, 101.5 (exactly at a step), 103.125, 105.0
    np.testing.assert_array_equal(nodes, sorted(set(grid + at_fix + [k - 1])))
    np.testing.assert_array_equal(fix_node[[0, 5]], -1)  # before the first step, after the last
    np.testing.assert_array_equal(nodes[fix_node[1:5]], at_fix)
    # a gap in the speed steps longer than max_fix_lag_s after a fix: no node for it
    t_gap = np.concatenate([t[:10], t[10:] + 2.0])
    _, fn = node_steps(t_gap, np.array([101.4, 103.2]), 1.0, 0.5)  # next steps 2.1 s / 0.3 s after
    assert fn[0] == -1 and fn[1] >= 0


def test_along_steps_returns_the_nodes_and_carries_the_odometry():
    rec = curvy_record(1)
    o0 = 0.002
    dr = dead_reckon(rec, o0)
    nodes = np.array([0, 40, 99, 150, 220, 299])
    rng = np.random.default_rng(5)
    node_pose = np.column_stack([rng.uniform(-100, 100, 6), rng.uniform(-100, 100, 6), rng.uniform(-math.pi, math.pi, 6)])
    off, sc = rng.normal(o0, 0.01, 6), rng.uniform(0.9, 1.1, 6)
    pose = along_steps(dr, nodes, node_pose, off, sc)
    np.testing.assert_allclose(pose[nodes], node_pose, atol=1e-12)
    # at the DR's own poses, offset o0 and unit scale it is the dead reckoning itself (yaw wrapped)
    dr_pose = np.column_stack([dr.east_m, dr.north_m, dr.theta_rad])[nodes]
    back = along_steps(dr, nodes, dr_pose, np.full(6, o0), np.ones(6))
    np.testing.assert_allclose(back[:, :2], np.column_stack([dr.east_m, dr.north_m]), atol=1e-9)
    np.testing.assert_allclose(wrap(back[:, 2] - dr.theta_rad), 0.0, atol=1e-12)
    # a scale of 2 doubles every step's distance from its node
    two = along_steps(dr, nodes, dr_pose, np.full(6, o0), np.full(6, 2.0))
    a = np.searchsorted(nodes, np.arange(len(rec)), side="right") - 1
    np.testing.assert_allclose(two[:, :2] - dr_pose[a, :2], 2.0 * (back[:, :2] - dr_pose[a, :2]), atol=1e-9)


def test_segment_sigmas_known_answers_and_floor_at_standstill():
    rec = curvy_record(0)
    pre = preintegrate(dead_reckon(rec, 0.0), rec, np.array([0, 100, 129, 299]))
    q_pos, q_yaw = 0.01, math.radians(0.1)
    sig = segment_sigmas(pre, q_pos, q_yaw)
    np.testing.assert_array_equal(sig[1], [POSITION_FLOOR_M, POSITION_FLOOR_M, HEADING_FLOOR_RAD])
    d, tau = pre.dist_m[0], pre.turn_s[0]
    var_th = q_yaw ** 2 * tau
    np.testing.assert_allclose(sig[0], [math.sqrt(q_pos * d + POSITION_FLOOR_M ** 2),
                                        math.sqrt(q_pos * d + d * d * var_th / 3.0 + POSITION_FLOOR_M ** 2),
                                        math.sqrt(var_th + HEADING_FLOOR_RAD ** 2)], rtol=1e-12)


# ---------------------------------------------------------------- initial.py
def rot(phi, xy):
    c, s = math.cos(phi), math.sin(phi)
    return xy @ np.array([[c, s], [-s, c]])


@pytest.mark.parametrize("phi", [0.7, -2.9, 3.1])
def testrigid_fit_recovers_a_rotation_and_translation(phi):
    rng = np.random.default_rng(7)
    src = rng.uniform(-50, 50, (20, 2))
    t = np.array([1234.5, -678.9])
    got_phi, got_t = rigid_fit(src, rot(phi, src) + t, rng.uniform(0.1, 5.0, 20))
    assert got_phi == pytest.approx(phi, abs=1e-12)
    np.testing.assert_allclose(got_t, t, atol=1e-9)


def test_initial_poses_recover_dr_laid_onto_noise_free_fixes():
    """A 200 s DR track rotated by 2 rad and moved: the fixes (1 Hz, at their nodes) are that track exactly."""
    rec = curvy_record(3, k=4000)
    dr = dead_reckon(rec, 0.0)
    nodes = np.arange(0, 4000, 4)
    t_node = rec.t_s[nodes]
    node_dr = np.column_stack([dr.east_m[nodes], dr.north_m[nodes], dr.theta_rad[nodes]])
    path = np.cumsum(np.abs(rec.dist_m))[nodes]
    phi, t = 2.0, np.array([5000.0, -300.0])
    truth = np.column_stack([rot(phi, node_dr[:, :2]) + t, wrap(node_dr[:, 2] + phi)])
    fix_node = np.arange(0, len(nodes), 5)
    got = initial_poses(t_node, node_dr, path, fix_node, truth[fix_node, :2], np.full(len(fix_node), 1.0))
    np.testing.assert_allclose(got[:, :2], truth[:, :2], atol=1e-6)
    np.testing.assert_allclose(wrap(got[:, 2] - truth[:, 2]), 0.0, atol=1e-9)


# ---------------------------------------------------------------- robust.py
def test_variance_factors_known_answers():
    t = np.arange(20.0)  # one 30 s window
    # |whitened| with median exactly 2: the robust spread is 1.4826 x 2
    r = np.column_stack([np.linspace(1.0, 3.0, 20), -np.linspace(1.0, 3.0, 20)])
    rep = np.ones(20, bool)
    np.testing.assert_allclose(variance_factors(t, r, 30.0, rep, 100.0, 0.25), 1.4826 * 2.0, rtol=1e-12)
    # Gaussian residuals of spread 3 (seeded): the factor is ~3
    g = 3.0 * np.random.default_rng(0).standard_normal((2000, 2))
    k = variance_factors(np.linspace(0.0, 29.0, 2000), g, 30.0, np.ones(2000, bool), 100.0, 0.25)
    assert k == pytest.approx(np.full(2000, 3.0), rel=0.05)
    # a spread of 0.5: never below 1 for a reported std, down to sqrt(min_default) = 0.6 for an assumed one
    small = 0.5 / 1.4826 * np.ones((20, 2))
    np.testing.assert_allclose(variance_factors(t, small, 30.0, rep, 100.0, 0.36), 1.0)
    np.testing.assert_allclose(variance_factors(t, small, 30.0, ~rep, 100.0, 0.36), 0.6, rtol=1e-12)
    np.testing.assert_allclose(variance_factors(t, small, 30.0, ~rep, 100.0, 0.16), 0.5, rtol=1e-12)
    # capped at max_std_factor, one for all or per fix (graph.max_std_factor for code fixes, ..._rtk for RTK)
    np.testing.assert_allclose(variance_factors(t, 100.0 * np.ones((20, 2)), 30.0, rep, 5.0, 0.25), 5.0)
    cap = np.where(np.arange(20) % 2 == 0, 25.0, 5.0)
    np.testing.assert_allclose(variance_factors(t, 100.0 * np.ones((20, 2)), 30.0, rep, cap, 0.25), cap)
    # each window its own spread; a window of fewer than three fixes keeps 1
    t2 = np.array([0.0, 1.0, 2.0, 3.0, 31.0, 32.0, 61.0])
    r2 = np.array([[2.0, 2.0]] * 4 + [[4.0, 4.0]] * 2 + [[9.0, 9.0]])
    np.testing.assert_allclose(variance_factors(t2, r2, 30.0, np.ones(7, bool), 100.0, 0.25),
                               [2.9652] * 4 + [1.0] * 3, rtol=1e-12)
    assert len(variance_factors(np.zeros(0), np.zeros((0, 2)), 30.0, np.zeros(0, bool), 100.0, 0.25)) == 0


def test_gm_weights_and_schedule_known_answers():
    c = 3.0
    assert gm_weights(np.array([0.0]), c, 1.0)[0] == 1.0
    assert gm_weights(np.array([c]), c, 1.0)[0] == pytest.approx(0.25, abs=1e-15)
    assert gm_weights(np.array([c]), c, 2.0)[0] == pytest.approx(4.0 / 9.0, abs=1e-15)
    w = gm_weights(np.linspace(0.0, 100.0, 101), c, 1.0)
    assert np.all(np.diff(w) < 0) and w[-1] < 1e-5  # falls with the residual towards 0
    assert gnc_schedule(4) == [8.0, 4.0, 2.0, 1.0]
    assert gnc_schedule(1) == [1.0]


def test_conflict_m_known_answer():
    t = np.array([0.0, 10.0, 20.0, 40.0, 50.0])
    resid = np.array([1.0, 2.0, 10.0, 3.0, 4.0])
    weight = np.array([1.0, 1.0, 0.0, 0.5, 1.0])
    # window 0: sqrt((0 + 0 + 100) / 3); window 1: sqrt((0.5 x 9 + 0) / 2)
    want = [math.sqrt(100.0 / 3.0)] * 3 + [math.sqrt(4.5 / 2.0)] * 2
    np.testing.assert_allclose(conflict_m(t, resid, weight, 30.0), want, rtol=1e-12)
    np.testing.assert_allclose(conflict_m(t, resid, np.ones(5), 30.0), 0.0)  # every fix believed: no conflict
    assert len(conflict_m(np.zeros(0), np.zeros(0), np.zeros(0), 30.0)) == 0


# ---------------------------------------------------------------- fixes.py
NAN = math.nan


def fixes_and_positions(rows):
    """rows: (t_s, fix, h_std, std_east, std_north, east_m)."""
    gf = [GnssFix(t_s=t, lat_deg=0.0, lon_deg=0.0, fix=f, h_std_m=h, std_east_m=se, std_north_m=sn) for t, f, h, se, sn, _ in rows]
    pos = [GnssPosition(t_s=t, east_m=e, north_m=2.0 * t, fix=f, h_std_m=h) for t, f, h, _, _, e in rows]
    return gf, pos


def test_fix_arrays_std_convention_and_selection():
    p = Params()
    s2 = math.sqrt(2.0)
    rows = [
        (1.0, 1, 2.0, NAN, NAN, 10.0),  # h_std only: h / sqrt(2) per axis
        (2.0, 5, 0.4, 0.1, 0.3, 11.0),  # per-axis std given: used as given
        (3.0, 4, NAN, NAN, NAN, 12.0),  # none: the fix type's default (RTK fixed), per axis
        (4.0, 1, NAN, NAN, NAN, 13.0),  # none: single point's default
        (5.0, 4, 0.001, NAN, NAN, 14.0),  # under the floor: floored
        (6.0, 0, 1.0, NAN, NAN, 15.0),  # fix 0: no position
        (7.0, 3, 1.0, NAN, NAN, 16.0),  # PPS (3): not in gnss.position_fixes
        (8.0, 2, 1.0, NAN, NAN, NAN),  # not finite
        (9.0, 2, 1.0, 0.0, NAN, 18.0),  # a zero std is no std: h / sqrt(2)
    ]
    a = fix_arrays(*fixes_and_positions(rows), p)
    np.testing.assert_array_equal(a.t_s, [1.0, 2.0, 3.0, 4.0, 5.0, 9.0])
    np.testing.assert_array_equal(a.east_m, [10.0, 11.0, 12.0, 13.0, 14.0, 18.0])
    np.testing.assert_array_equal(a.north_m, 2.0 * a.t_s)
    np.testing.assert_array_equal(a.fix, [1, 5, 4, 1, 4, 2])
    want_e = [2.0 / s2, 0.1, p.gnss.std_fixed_m / s2, p.gnss.std_single_m / s2, p.gnss.min_std_m, 1.0 / s2]
    want_n = [2.0 / s2, 0.3, p.gnss.std_fixed_m / s2, p.gnss.std_single_m / s2, p.gnss.min_std_m, 1.0 / s2]
    np.testing.assert_allclose(a.std_east_m, want_e, rtol=1e-12)
    np.testing.assert_allclose(a.std_north_m, want_n, rtol=1e-12)
    assert not a.refused.any()
    # gnss.position_fixes decides: without single point, the single fixes are left out
    b = fix_arrays(*fixes_and_positions(rows), p.with_overrides({"gnss.position_fixes": [2, 4, 5]}))
    np.testing.assert_array_equal(b.t_s, [2.0, 3.0, 5.0, 9.0])


def test_fix_arrays_refused_by_stamp():
    rows = [(t, 1, 1.0, NAN, NAN, 0.0) for t in (10.0, 10.2, 10.4, 10.6, 10.8)]
    verdicts = [(10.2, 1.0), (10.4, 0.0), (10.8, 1.0), (10.5, 1.0), (99.0, 1.0)]  # 10.5, 99: no such fix
    a = fix_arrays(*fixes_and_positions(rows), Params(), verdicts)
    np.testing.assert_array_equal(a.refused, [False, True, False, False, True])
    assert not fix_arrays(*fixes_and_positions(rows), Params(), [(10.2, 0.0)]).refused.any()
    assert not fix_arrays(*fixes_and_positions(rows), Params(), []).refused.any()


def test_fix_arrays_std_reported_only_where_the_receiver_gave_one():
    rows = [(1.0, 1, 2.0, NAN, NAN, 0.0), (2.0, 5, NAN, 0.1, 0.3, 0.0), (3.0, 4, NAN, NAN, NAN, 0.0)]
    a = fix_arrays(*fixes_and_positions(rows), Params())
    np.testing.assert_array_equal(a.std_reported, [True, True, False])

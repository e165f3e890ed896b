"""The batch factor graph over a whole drive (``rtkdr run --smooth``, ``graph.smoother = graph``).

Built in bulk from arrays (the odometry record preintegrated with numpy, one factor per segment / fix) and
solved by Gauss-Newton in passes (docs/algorithm.md "Robust scheme"): from the causal run's pose, the graduated
Geman-McClure kernel on the fixes, the std scaled by their spread; where the causal run has no pose, least
squares from the DR laid onto the fixes (:mod:`rtkdr.graph.initial`) first (robust kernels from a cold start
fail); then the bias budget checked; h_std from the marginal covariances. GTSAM linearises and eliminates
(COLAMD ordering, multifrontal Cholesky, QR where Cholesky fails); the loop is ours, a plain function, so each
pass is visible (:class:`GraphSolution`.passes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rtkdr.core.types import Calibration
from rtkdr.graph.factors.gnss_bias import gauss_markov_factor
from rtkdr.graph.factors.gnss_position import gnss_position_factor, gnss_position_residuals
from rtkdr.graph.factors.gnss_velocity import course_factor, speed_factor
from rtkdr.graph.factors.odometry import odometry_factor
from rtkdr.graph.factors.priors import bias_prior_factor, bias_walk_factor, gnss_bias_prior_factor, latency_prior_factor
from rtkdr.graph.factors.standstill import offset_at_rest_factor
from rtkdr.graph.fixes import FixArrays
from rtkdr.graph.initial import initial_poses
from rtkdr.graph.robust import bias_rms_m, conflict_m, gm_weights, gnc_schedule, variance_factors
from rtkdr.graph.preintegration import OdometryRecord, along_steps, dead_reckon, node_steps, preintegrate, segment_sigmas

SPEED_WINDOW_S = 0.5  # wheels' speed and yaw rate for the velocity factors: over this long around the fix
MAX_FIX_LAG_S = 0.5  # a fix further than this before the next speed step falls in a gap of the speed sensor: not used
RTK_FIXES = (4, 5)  # GGA quality: RTK fixed, RTK float (carrier-phase fixes)
STEP_TOL = 1e-3  # Gauss-Newton stops when no state moves by more than this (m, rad, m/s ... alike)
MIN_WEIGHT = 1e-6  # a weight below this is this: GTSAM eliminates the latency, tied to every fix, last, and a
# dynamic range of 1e12 in the weights made that step indeterminate (single-5hz urban canyon, seed 1)
FRONT_END_WEIGHT = 1e-4  # a refused fix starts at 1 % of its std-weight in sigma terms (1e-4 in weight)


@dataclass(frozen=True)
class GraphSolution:
    """Per record step (K,): pose (K, 3) [east_m, north_m, yaw_rad], h_std_m (horizontal 1-sigma, hypot of the
    axes), heading_std_rad, yaw_offset_rps, wheel_scale; the latency [s] (total); per used fix (F,): its record
    index into the fixes given (fix_index), whitened residual norm, robust weight and std scale (variance
    factor) at the solution; passes: (name, Gauss-Newton iterations)."""

    t_s: np.ndarray
    pose: np.ndarray
    h_std_m: np.ndarray
    heading_std_rad: np.ndarray
    yaw_offset_rps: np.ndarray
    wheel_scale: np.ndarray
    latency_s: float
    fix_index: np.ndarray
    fix_residual_sigma: np.ndarray
    fix_weight: np.ndarray
    fix_std_factor: np.ndarray
    passes: list[tuple[str, int]] = field(default_factory=list)
    n_nodes: int = 0
    n_velocity: int = 0  # fixes whose course and speed became factors


def _keys(gtsam):
    x = lambda i: gtsam.symbol("x", int(i))  # noqa: E731
    b = lambda i: gtsam.symbol("b", int(i))  # noqa: E731
    g = lambda i: gtsam.symbol("g", int(i))  # noqa: E731
    return x, b, g, gtsam.symbol("l", 0)


def gauss_newton(gtsam, graph, values, max_iterations: int, ordering=None) -> tuple[object, int, object]:
    """Gauss-Newton: linearise, eliminate, retract, until the largest step is below STEP_TOL (metres and radians
    alike: a millimetre, a twentieth of a degree's thousandth) or max_iterations. The error is not evaluated on
    the way (a second pass through every Python factor): the start is the causal run or a least-squares
    solution, where Gauss-Newton on this nearly linear problem does not overshoot. Returns the values, the
    iterations and the ordering (COLAMD once per graph structure, reused)."""
    it = 0
    for it in range(1, max_iterations + 1):
        lin = graph.linearize(values)
        if ordering is None:
            ordering = gtsam.Ordering.ColamdGaussianFactorGraph(lin)
        try:
            delta = lin.optimize(ordering)
        except RuntimeError:  # Cholesky's pivot cancelled (GTSAM: "indeterminate system"): QR does not square the system
            delta = lin.eliminateMultifrontal(ordering, gtsam.EliminateQR).optimize()
        values = values.retract(delta)
        if np.max(np.abs(delta.vector()), initial=0.0) < STEP_TOL:
            break
    return values, it, ordering


def solve(rec: OdometryRecord, fixes: FixArrays, params, start: Calibration, calibrated: bool,
          causal_pose: np.ndarray | None = None, causal_latency_s: float = math.nan) -> GraphSolution:
    """The batch graph over the record and fixes (see the module docstring). causal_pose: (K, 3) the causal run's
    pose at each record step (nan before it initialised): the start where it has one. causal_latency_s: the GNSS
    latency the causal run ended with (configured + learned) [s]: the latency prior's mean when given."""
    import gtsam

    p, gp, ep = params, params.graph, params.ekf
    x_key, b_key, g_key, l_key = _keys(gtsam)
    latency0 = causal_latency_s if math.isfinite(causal_latency_s) else p.gnss.latency_s + start.gnss_latency_s
    dr = dead_reckon(rec, start.yaw_offset_rps)
    nodes, fix_node = node_steps(rec.t_s, fixes.t_s - latency0, gp.node_spacing_s, MAX_FIX_LAG_S)
    used = np.flatnonzero(fix_node >= 0)
    fx = fixes.take(used)
    fix_node = fix_node[used]
    pre = preintegrate(dr, rec, nodes)
    sig = segment_sigmas(pre, ep.pos_noise_m2_per_m, math.radians(ep.yaw_noise_dps))
    t_node = rec.t_s[nodes]
    t0 = rec.t_s[0]
    # odometry bias nodes: one per bias_spacing_s of time, numbered 0..
    b_of_node = np.unique(np.floor((t_node - t0) / gp.bias_spacing_s), return_inverse=True)[1]
    n_b = int(b_of_node.max()) + 1
    b_time = t_node[np.searchsorted(b_of_node, np.arange(n_b))]
    # GNSS bias nodes: one per gnss_bias_spacing_s
    n_fix = len(fx)
    g_of_fix = np.unique(np.floor((fx.t_s - t0) / gp.gnss_bias_spacing_s), return_inverse=True)[1] if n_fix else np.zeros(0, int)
    n_g = int(g_of_fix.max()) + 1 if n_fix else 0
    shares = np.array([gp.budget(k)[0] for k in fx.fix]) if n_fix else np.zeros(0)
    taus = np.array([gp.budget(k)[1] for k in fx.fix]) if n_fix else np.zeros(0)
    white = np.column_stack([fx.std_east_m, fx.std_north_m]) * np.sqrt(1.0 - shares)[:, None]
    bias_sigma = np.hypot(fx.std_east_m, fx.std_north_m) / math.sqrt(2.0) * np.sqrt(shares)
    fix_step = nodes[fix_node]
    speed = np.where(rec.dt_s > 0, rec.dist_m / np.where(rec.dt_s > 0, rec.dt_s, 1.0), 0.0)[fix_step] * start.wheel_scale
    fix_dt = rec.t_s[fix_step] - fx.t_s
    fix_en = np.column_stack([fx.east_m, fx.north_m])
    lever = (p.gnss.lever_arm_x_m, p.gnss.lever_arm_y_m)

    base = gtsam.NonlinearFactorGraph()
    for m in range(len(nodes) - 1):
        base.add(odometry_factor(gtsam, x_key(m), x_key(m + 1), b_key(b_of_node[m]), pre.delta[m],
                                 pre.d_delta_d_offset[m], dr.offset0_rps, sig[m]))
    off_std = math.radians(ep.calibrated_offset_std_dps if calibrated else ep.initial_offset_std_dps)
    sc_std = ep.calibrated_scale_std_frac if calibrated else ep.initial_scale_std_frac
    base.add(bias_prior_factor(gtsam, b_key(0), start.yaw_offset_rps, off_std, start.wheel_scale, sc_std))
    for j in range(n_b - 1):
        base.add(bias_walk_factor(gtsam, b_key(j), b_key(j + 1), b_time[j + 1] - b_time[j],
                                  math.radians(ep.offset_walk_dps), ep.scale_walk_frac))
    lat_std = ep.calibrated_latency_std_s if calibrated else ep.initial_latency_std_s
    base.add(latency_prior_factor(gtsam, l_key, latency0, lat_std))
    _add_rest(base, gtsam, rec, b_of_node, nodes, b_key, p)
    n_velocity = _add_velocity(base, gtsam, rec, fx, fix_step, fix_node, b_of_node, x_key, b_key, start, lever, p)
    if n_g:
        first = np.searchsorted(g_of_fix, np.arange(n_g))
        g_sig = np.array([np.median(v) for v in np.split(bias_sigma, first[1:])])
        g_tau = np.array([np.median(v) for v in np.split(taus, first[1:])])
        g_t = fx.t_s[first]

    def with_fixes(sigmas: np.ndarray, bias_sig: np.ndarray | None = None):
        """The base graph, the GNSS bias chain (stationary 1-sigma per bias node, default the budget's) and the
        fixes (white 1-sigma per axis, (F, 2))."""
        graph = gtsam.NonlinearFactorGraph(base)
        if n_g:
            bs = g_sig if bias_sig is None else bias_sig
            graph.add(gnss_bias_prior_factor(gtsam, g_key(0), bs[0]))
            for j in range(n_g - 1):
                graph.add(gauss_markov_factor(gtsam, g_key(j), g_key(j + 1), g_t[j + 1] - g_t[j], g_tau[j + 1],
                                              max(bs[j + 1], 1e-4)))
        for i in range(n_fix):
            graph.add(gnss_position_factor(gtsam, x_key(fix_node[i]), g_key(g_of_fix[i]), l_key, fix_en[i], sigmas[i],
                                           lever, speed[i], fix_dt[i], None))
        return graph

    def whitened(values, sigmas: np.ndarray) -> np.ndarray:
        poses = gtsam.utilities.extractPose2(values)
        g = gtsam.utilities.extractVectors(values, "g") if n_g else np.zeros((1, 2))
        r = gnss_position_residuals(poses[fix_node], g[g_of_fix], float(values.atVector(l_key)[0]), fix_en, lever,
                                    speed, fix_dt)
        return r / sigmas

    # the start: DR laid onto the fixes
    node_dr = np.column_stack([dr.east_m[nodes], dr.north_m[nodes], dr.theta_rad[nodes]])
    path = np.cumsum(np.abs(rec.dist_m))[nodes]
    start_pose = initial_poses(t_node, node_dr, path, fix_node, fix_en, np.hypot(fx.std_east_m, fx.std_north_m))
    if causal_pose is not None:
        c = causal_pose[nodes]
        ok = np.isfinite(c).all(axis=1)
        start_pose[ok] = c[ok]
    values = gtsam.Values()
    for m, (e, n, y) in enumerate(start_pose):
        values.insert(x_key(m), gtsam.Pose2(float(e), float(n), float(y)))
    for j in range(n_b):
        values.insert(b_key(j), np.array([start.yaw_offset_rps, start.wheel_scale]))
    for j in range(n_g):
        values.insert(g_key(j), np.zeros(2))
    values.insert(l_key, np.array([latency0]))

    passes = []
    ordering = None  # the same graph structure in every pass: one COLAMD ordering
    # 1. least squares with the receiver's std; fixes the causal run refused for a reason against GNSS (3.3's
    #    interval-DR validation, the innovation gate) start at a weight of FRONT_END_WEIGHT: the front end
    w0 = np.where(fx.refused, FRONT_END_WEIGHT, 1.0)
    # from the causal start the robust kernel is the only pass; without a kernel (graph.robust = none), or from
    # the DR start, least squares first
    from_causal = causal_pose is not None and np.isfinite(causal_pose).all(axis=1).mean() > 0.5 and gp.robust != "none"
    if not from_causal:
        values, it, ordering = gauss_newton(gtsam, with_fixes(white / np.sqrt(w0)[:, None]), values, gp.max_iterations, ordering)
        passes.append(("least squares", it))
    # 2. the std checked against the fixes' own spread (the fixes the front end kept), least squares again
    keep = ~fx.refused if (~fx.refused).sum() >= 3 else np.ones(n_fix, bool)
    kappa = np.ones(n_fix)
    cap = np.where(np.isin(fx.fix, RTK_FIXES), gp.max_std_factor_rtk, gp.max_std_factor)
    kappa_keep = variance_factors(fx.t_s[keep], whitened(values, white)[keep], gp.variance_window_s,
                                  fx.std_reported[keep], cap[keep], ep.min_inflation_default_std)
    kappa[keep] = kappa_keep
    # a fix the causal run refused keeps its receiver's std: it may come back only as consistent with the
    # solution as its receiver says it is (scaled, a lie that is a window's majority would look ordinary)
    sigmas = white * kappa[:, None]
    if n_g:  # a receiver that under-reports its white error under-reports its slow one too
        g_sig = g_sig * np.array([np.median(v) for v in np.split(kappa, first[1:])])
    if not from_causal:
        values, it, ordering = gauss_newton(gtsam, with_fixes(sigmas / np.sqrt(w0)[:, None]), values, gp.max_iterations, ordering)
        passes.append(("std from the spread", it))
    # 3. the robust kernel from that solution, graduated over a few stages (every fix, refused ones too, is
    #    weighed again by its residual: a fix the causal run refused wrongly comes back)
    weight = w0
    if gp.robust == "gnc" and n_fix:
        c = gp.robust_k
        total = 0
        for mu in gnc_schedule(gp.robust_stages):
            weight = gm_weights(np.linalg.norm(whitened(values, sigmas), axis=1), c, mu)
            values, it, ordering = gauss_newton(gtsam, with_fixes(sigmas / np.sqrt(np.maximum(weight, MIN_WEIGHT))[:, None]),
                                                values, 2 if mu > 1.0 else gp.max_iterations, ordering)
            total += it
        passes.append(("geman-mcclure", total))
    final_sigmas = sigmas / np.sqrt(np.maximum(weight, MIN_WEIGHT))[:, None]
    bias_sig = g_sig if n_g else None
    if n_g:
        # 4. the bias budget checked against the biases found (one EM step for a variance, without the posterior
        #    term: a floor): per window of the bias time constant, the RMS of the estimated bias
        g_est = gtsam.utilities.extractVectors(values, "g")
        bias_sig = np.maximum(g_sig, bias_rms_m(g_t, g_est, np.maximum(g_tau, gp.variance_window_s)))
        if np.any(bias_sig > 1.2 * g_sig):
            values, it, ordering = gauss_newton(gtsam, with_fixes(final_sigmas, bias_sig), values, gp.max_iterations, ordering)
            passes.append(("bias budget from the biases found", it))
    graph = with_fixes(final_sigmas, bias_sig)

    node_pose = gtsam.utilities.extractPose2(values)
    bias = gtsam.utilities.extractVectors(values, "b")
    try:
        marg = gtsam.Marginals(graph, values)
    except RuntimeError:  # as in gauss_newton: Cholesky's pivot cancelled, QR's Bayes tree gives the same marginals
        lin = graph.linearize(values)
        marg = lin.eliminateMultifrontal(ordering or gtsam.Ordering.ColamdGaussianFactorGraph(lin), gtsam.EliminateQR)
    cov = [marg.marginalCovariance(x_key(m)) for m in range(len(nodes))]
    node_h = np.array([math.sqrt(max(c[0, 0] + c[1, 1], 0.0)) for c in cov])
    node_hd = np.array([math.sqrt(max(c[2, 2], 0.0)) for c in cov])
    off_node, sc_node = bias[b_of_node, 0], bias[b_of_node, 1]
    pose = along_steps(dr, nodes, node_pose, off_node, sc_node)
    a = np.searchsorted(nodes, np.arange(len(rec)), side="right") - 1
    b = np.minimum(a + 1, len(nodes) - 1)
    # between nodes the std grows along the segment and falls to the next node's: the larger of the two ends;
    # where the fixes disagree among themselves, at least that disagreement (robust.conflict_m)
    h_std = np.maximum(node_h[a], node_h[b])
    if n_fix:
        resid_m = np.linalg.norm(whitened(values, np.ones_like(sigmas)), axis=1)
        conflict = conflict_m(fx.t_s, resid_m, weight, gp.variance_window_s)
        at_fix = np.clip(np.searchsorted(fx.t_s - latency0, rec.t_s), 0, n_fix - 1)
        h_std = np.hypot(h_std, conflict[at_fix])
    return GraphSolution(
        t_s=rec.t_s, pose=pose, h_std_m=h_std, heading_std_rad=np.maximum(node_hd[a], node_hd[b]),
        yaw_offset_rps=off_node[a], wheel_scale=sc_node[a], latency_s=float(values.atVector(l_key)[0]),
        fix_index=used, fix_residual_sigma=np.linalg.norm(whitened(values, sigmas), axis=1), fix_weight=weight,
        fix_std_factor=kappa, passes=passes, n_nodes=len(nodes), n_velocity=n_velocity,
    )


def _add_velocity(graph, gtsam, rec: OdometryRecord, fx: FixArrays, fix_step, fix_node, b_of_node, x_key, b_key,
                  start: Calibration, lever, p) -> int:
    """The receiver's course and speed (factors/gnss_velocity.py) where it gives them and the car moves faster
    than graph.course_min_speed_mps; returns how many fixes gave them."""
    gp = p.graph
    # the wheels' speed and the yaw rate over SPEED_WINDOW_S around the fix: one step of a pulse counter is
    # quantised to a tooth (ticks-100hz: 2 cm in 14 cm, 15 %), a window of steps is not
    t = rec.t_s
    lo = np.searchsorted(t, t[fix_step] - 0.5 * SPEED_WINDOW_S, side="left")
    hi = np.maximum(np.searchsorted(t, t[fix_step] + 0.5 * SPEED_WINDOW_S, side="right") - 1, lo + 1)
    hi = np.minimum(hi, len(t) - 1)
    lo = np.minimum(lo, hi - 1)
    c_dist = np.cumsum(rec.dist_m)
    c_yaw = np.cumsum(rec.yaw_int_rad - start.yaw_offset_rps * rec.turn_s)
    span = t[hi] - t[lo]
    ok_span = span > 0
    span = np.where(ok_span, span, np.inf)
    raw = (c_dist[hi] - c_dist[lo]) / span
    omega = (c_yaw[hi] - c_yaw[lo]) / span
    use = (np.isfinite(fx.course_yaw_rad) & np.isfinite(fx.speed_mps) & (fx.speed_mps >= gp.course_min_speed_mps)
           & (raw * start.wheel_scale >= gp.course_min_speed_mps) & ~rec.still[fix_step] & ok_span)
    robust = gtsam.noiseModel.mEstimator.Cauchy.Create(gp.robust_k) if gp.robust != "none" else None
    floor = math.radians(gp.course_floor_deg)
    for i in np.flatnonzero(use):
        v = float(fx.speed_mps[i])
        graph.add(course_factor(gtsam, x_key(fix_node[i]), fx.course_yaw_rad[i], v, omega[i], lever,
                                math.hypot(gp.doppler_speed_std_mps / v, floor), robust))
        graph.add(speed_factor(gtsam, b_key(b_of_node[fix_node[i]]), raw[i], v, gp.doppler_speed_std_mps, robust))
    return int(use.sum())


def _add_rest(graph, gtsam, rec: OdometryRecord, b_of_node, nodes, b_key, p) -> None:
    """standstill: per bias node, the mean raw yaw rate over its time at rest (at least standstill.min_duration_s)."""
    b_of_step = b_of_node[np.searchsorted(nodes, np.arange(len(rec)), side="right") - 1]
    still = rec.still & (rec.dt_s > 0)
    if not still.any():
        return
    t_still = np.bincount(b_of_step[still], weights=rec.dt_s[still], minlength=int(b_of_node.max()) + 1)
    r_still = np.bincount(b_of_step[still], weights=rec.yaw_int_rad[still], minlength=len(t_still))
    q = math.radians(p.ekf.yaw_noise_dps)
    for j in np.flatnonzero(t_still >= p.standstill.min_duration_s):
        graph.add(offset_at_rest_factor(gtsam, b_key(j), r_still[j] / t_still[j], t_still[j], q))

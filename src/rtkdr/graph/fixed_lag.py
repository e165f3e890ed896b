"""The causal factor graph: iSAM2 over a sliding window (``fusion.method = graph``; beyond the paper,
docs/algorithm.md "Factor graph, causal").

The same factors as the batch graph (:mod:`rtkdr.graph.batch`), added as the drive goes: a pose node every
``graph.node_spacing_s`` and at each fix's time of validity, the odometry between nodes preintegrated at the
current offset estimate (:mod:`rtkdr.graph.preintegration`, its offset Jacobian carries later changes), the
odometry bias ``b`` per ``graph.bias_spacing_s`` as a random walk, the GNSS error bias ``g`` per
``graph.gnss_bias_spacing_s`` as a Gauss-Markov chain, the yaw rate at rest. GTSAM's
:class:`IncrementalFixedLagSmoother` keeps the last ``graph.lag_s`` and marginalises what falls out (the bias
keys are kept in the window while nodes still use them: their timestamps move with the newest
node that does).

Fixes carry a Cauchy kernel (``graph.robust_k`` sigmas) on their white error: a fix far from the window's
solution weighs little, and iSAM2 relinearises as it moves. The causal Kalman filter is the front end (3.3:
interval-DR validation, the innovation gate): a fix it refused is left out, unless the graph's own prediction
agrees with it (Mahalanobis distance within OWN_GATE_SIGMA), so a filter that has lost its way cannot make the
graph refuse good fixes for ever. The GNSS latency is the engine's (its clock regression), not a state here.

This module is the graph; :mod:`rtkdr.graph.causal` drives it from the engine's samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.core.types import Calibration
from rtkdr.graph.batch import _keys
from rtkdr.graph.factors.gnss_bias import gauss_markov_factor
from rtkdr.graph.factors.gnss_position import gnss_position_factor, gnss_position_residuals
from rtkdr.graph.factors.odometry import odometry_factor
from rtkdr.graph.factors.priors import bias_prior_factor, bias_walk_factor, gnss_bias_prior_factor
from rtkdr.graph.factors.standstill import offset_at_rest_factor
from rtkdr.graph.preintegration import OdometryRecord, dead_reckon, preintegrate, segment_sigmas

OWN_GATE_SIGMA = 3.03  # sqrt of chi2(2 dof, 99 %): a refused fix this close to the graph's prediction is used
RELINEARIZE_THRESHOLD = 0.01  # iSAM2: relinearise a variable whose step exceeds 1 cm / 0.01 rad (0.6 deg)
MAX_FIX_RESULTS = 256  # fixes whose residual and weight are kept for the step outputs
ZERO_ROW = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the node's own step, so a segment's DR starts at the node


@dataclass(frozen=True)
class Fix:
    """A fix as the graph takes it: receiver stamp t_s, its valid time, antenna east_m/north_m, GGA fix code, per-axis 1-sigma
    (white part, bias part) [m], refused by the front end."""

    t_s: float
    t_valid_s: float  # the time it is valid at: the stamp minus the engine's latency (its clock regression, 3.3)
    east_m: float
    north_m: float
    fix: int
    white_std_m: float
    bias_std_m: float
    bias_tau_s: float
    refused: bool


@dataclass(frozen=True)
class NodeEstimate:
    """The newest node after an update: its step time t_s, pose (east_m, north_m, yaw_rad), its horizontal and
    heading 1-sigma, the odometry bias (yaw-rate offset [rad/s], wheel scale [1]) and the latency [s]."""

    t_s: float
    east_m: float
    north_m: float
    yaw_rad: float
    h_std_m: float
    heading_std_rad: float
    yaw_offset_rps: float
    wheel_scale: float
    latency_s: float


def segment(rows: list[tuple], offset0_rps: float):
    """One segment's preintegration from rows (the steps after the node, up to and including the next node's):
    (delta (3,), d delta / d offset (3,), 1-sigma (3,) before the noise scale) -- see preintegration.py."""
    rec = OdometryRecord.from_rows([ZERO_ROW, *rows])
    dr = dead_reckon(rec, offset0_rps)
    pre = preintegrate(dr, rec, np.array([0, len(rows)]))
    return pre


class FixedLagGraph:
    """The window: :meth:`start` once with the first stretch (poses laid onto the fixes), then :meth:`add_node`
    per node with the fixes at it. Every call ends in one iSAM2 update."""

    def __init__(self, params, start: Calibration, calibrated: bool, latency_s: float):
        import gtsam

        self.gtsam = gtsam
        self.p = p = params
        gp, ep = p.graph, p.ekf
        isam = gtsam.ISAM2Params()
        isam.setRelinearizeThreshold(RELINEARIZE_THRESHOLD)
        isam.relinearizeSkip = 1  # every update: the Cauchy weights move with the window (every 10th: 0.50 -> 0.73 m, urban-canyon s1)
        self.smoother = gtsam.IncrementalFixedLagSmoother(gp.lag_s, isam)
        self.x, self.b, self.g, _ = _keys(gtsam)
        self.robust = gtsam.noiseModel.mEstimator.Cauchy.Create(gp.robust_k) if gp.robust != "none" else None
        self.lever = (p.gnss.lever_arm_x_m, p.gnss.lever_arm_y_m)
        self.pos_noise = ep.pos_noise_m2_per_m
        self.yaw_noise = math.radians(ep.yaw_noise_dps)
        self.start_cal, self.calibrated = start, calibrated
        self.n = 0  # nodes so far
        self.t_node: list[float] = []  # their step times (all: a float per 0.2 s, 18k per hour)
        self.node_b: list[int] = []  # each node's bias key index
        self.t0 = math.nan
        self.j_b = -1  # current odometry bias key index
        self.j_g = -1  # newest GNSS bias key index
        self.t_g = -math.inf  # its time (receiver stamp)
        self.t_g_node = -math.inf  # the newest node step time it is stamped with (its place in the window)
        self.rest_s = self.rest_rad = 0.0  # time at rest and raw yaw integral over it, current bias key
        self.bias = (start.yaw_offset_rps, start.wheel_scale)
        self.latency_s = latency_s
        self.estimate: NodeEstimate | None = None
        self.g_est = np.zeros(2)
        self.used = self.refused_used = self.dropped = 0
        self._graph = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._stamps: dict[int, float] = {}
        self._added: list[tuple] = []  # the fixes of the update being built: (fix, node, bias key, node t, speed, sigma)
        # receiver stamp -> (whitened residual [1], Cauchy weight [1]) at the update after it (the epoch debugger)
        self.fix_results: dict[float, tuple[float, float]] = {}

    # ------------------------------------------------------------------ building one update
    def _stamp(self, key: int, t_s: float) -> None:
        self._stamps[key] = t_s

    def _bias_key_for(self, t_s: float) -> int:
        """The odometry bias key index for a node at t_s: a new key (random walk from the last) per bias_spacing_s."""
        gp, ep = self.p.graph, self.p.ekf
        j = int(math.floor((t_s - self.t0) / gp.bias_spacing_s))
        if j == self.j_b:
            return j
        if self.j_b < 0:
            off_std = math.radians(ep.calibrated_offset_std_dps if self.calibrated else ep.initial_offset_std_dps)
            sc_std = ep.calibrated_scale_std_frac if self.calibrated else ep.initial_scale_std_frac
            self._graph.add(bias_prior_factor(self.gtsam, self.b(j), self.start_cal.yaw_offset_rps, off_std,
                                              self.start_cal.wheel_scale, sc_std))
        else:
            self._close_rest()
            self._graph.add(bias_walk_factor(self.gtsam, self.b(self.j_b), self.b(j), (j - self.j_b) * gp.bias_spacing_s,
                                             math.radians(ep.offset_walk_dps), ep.scale_walk_frac))
        self._values.insert(self.b(j), np.array(self.bias))
        self.j_b = j
        return j

    def _close_rest(self) -> None:
        """standstill: the bias key's mean raw yaw rate over its time at rest, as the batch graph's _add_rest."""
        if self.rest_s >= self.p.standstill.min_duration_s:
            self._graph.add(offset_at_rest_factor(self.gtsam, self.b(self.j_b), self.rest_rad / self.rest_s, self.rest_s,
                                                  self.yaw_noise))
        self.rest_s = self.rest_rad = 0.0

    def _gnss_bias_key(self, f: Fix) -> int:
        gp = self.p.graph
        j = int(math.floor((f.t_s - self.t0) / gp.gnss_bias_spacing_s))
        if j <= self.j_g:  # a fix older than the newest bias key's (one that came late): that key's
            return self.j_g
        g = self.gtsam
        in_window = self.j_g >= 0 and f.t_s - self.t_g < gp.lag_s
        if in_window:
            self._graph.add(gauss_markov_factor(g, self.g(self.j_g), self.g(j), f.t_s - self.t_g, f.bias_tau_s,
                                                max(f.bias_std_m, 1e-4)))
            self._values.insert(self.g(j), self.g_est.copy())
        else:  # the first, or after a gap longer than the window: the bias's stationary spread
            self._graph.add(gnss_bias_prior_factor(g, self.g(j), f.bias_std_m))
            self._values.insert(self.g(j), np.zeros(2))
        self.j_g, self.t_g = j, f.t_s
        return j

    def _add_fix(self, f: Fix, node: int, node_t_s: float, speed_mps: float, predicted: tuple[float, float, float],
                 h_std_m: float) -> None:
        """One fix on node ``node`` (step time node_t_s); predicted: the pose there before this update."""
        refused = f.refused
        if refused:  # the graph's own gate: the front end may be the one that is lost
            r = gnss_position_residuals(np.array([predicted]), self.g_est[None, :], 0.0,
                                        np.array([[f.east_m, f.north_m]]), self.lever, np.array([speed_mps]),
                                        np.array([node_t_s - f.t_valid_s]))[0]
            var = f.white_std_m ** 2 + f.bias_std_m ** 2 + h_std_m ** 2
            refused = not (math.hypot(r[0], r[1]) <= OWN_GATE_SIGMA * math.sqrt(var))
        if refused:  # no information: a lie the front end caught weighs on the window for as long as it is in it
            self.refused_used += 1
            self._result(f.t_s, math.nan, 0.0)
            return
        sigma = f.white_std_m
        j_before = self.j_g
        j = self._gnss_bias_key(f)
        if j != j_before:
            self.t_g_node = -math.inf
        self._graph.add(gnss_position_factor(self.gtsam, self.x(node), self.g(j), None, (f.east_m, f.north_m),
                                             (sigma, sigma), self.lever, speed_mps, node_t_s - f.t_valid_s, self.robust))
        self._stamp(self.g(j), node_t_s)
        self.t_g_node = max(self.t_g_node, node_t_s)
        self._added.append((f, node, j, node_t_s, speed_mps, sigma))
        self.used += 1

    def _new_node(self, t_s: float, guess: tuple[float, float, float]) -> int:
        m = self.n
        self.n += 1
        self.t_node.append(t_s)
        j = self._bias_key_for(t_s)
        self.node_b.append(j)
        self._values.insert(self.x(m), self.gtsam.Pose2(*guess))
        self._stamp(self.x(m), t_s)
        self._stamp(self.b(j), t_s)
        return m

    def _odometry(self, m_from: int, m_to: int, rows: list[tuple]) -> None:
        pre = segment(rows, self.bias[0])
        sig = segment_sigmas(pre, self.pos_noise, self.yaw_noise)[0]
        self._graph.add(odometry_factor(self.gtsam, self.x(m_from), self.x(m_to), self.b(self.node_b[m_from]), pre.delta[0],
                                        pre.d_delta_d_offset[0], self.bias[0], sig))
        for t, dt, _, yaw, _, still in rows:
            if still and dt > 0:
                self.rest_s += dt
                self.rest_rad += yaw

    # ------------------------------------------------------------------ the two entry points
    def start(self, t_s: float, pose: tuple[float, float, float], sigmas: tuple[float, float, float]) -> None:
        """The first node at step time t_s: its pose and 1-sigma (east_m, north_m, yaw_rad) from the stretch
        before it (:func:`rtkdr.graph.start.start_pose`: the DR laid onto the fixes so far)."""
        g = self.gtsam
        self.t0 = t_s
        m = self._new_node(t_s, pose)
        # GTSAM perturbs a Pose2 in its body frame: the east/north sigmas turned into it (a round one is the same)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        cov = rot @ np.diag(np.square(sigmas)) @ rot.T
        self._graph.add(g.PriorFactorPose2(self.x(m), g.Pose2(*pose), g.noiseModel.Gaussian.Covariance(cov)))
        self.update()

    def add_node(self, t_s: float, rows: list[tuple], guess: tuple[float, float, float],
                 fixes: list[tuple[Fix, float, float, tuple[float, float, float], float]], late: list) -> None:
        """A node at step time t_s after ``rows`` (the steps since the last node) with start value ``guess``;
        fixes: (fix, node step time, speed [m/s], predicted pose, h_std [m]) at this node; late: the same for
        fixes at earlier nodes still in the window, with their node index first."""
        m = self._new_node(t_s, guess)
        self._odometry(m - 1, m, rows)
        for node, f, node_t, speed, pred, h in late:  # the older first (their GNSS bias keys are in time order)
            self._add_fix(f, node, node_t, speed, pred, h)
        for f, node_t, speed, pred, h in fixes:
            self._add_fix(f, m, node_t, speed, pred, h)
        self.update()

    def node_for(self, t_s: float) -> int:
        """The node nearest t_s among those still in the window, or -1."""
        lo = max(0, self.n - int(self.p.graph.lag_s / max(self.p.graph.node_spacing_s, 1e-3)) - 2)
        best, best_dt = -1, math.inf
        for m in range(self.n - 1, lo - 1, -1):
            d = abs(self.t_node[m] - t_s)
            if d < best_dt:
                best, best_dt = m, d
            elif self.t_node[m] < t_s:
                break
        if best >= 0 and self.t_node[-1] - self.t_node[best] >= self.p.graph.lag_s - self.p.graph.node_spacing_s:
            return -1
        return best

    def update(self) -> None:
        """One iSAM2 update with what was built since the last, then the newest node's estimate and 1-sigma."""
        g = self.gtsam
        stamps = g.FixedLagSmootherKeyTimestampMap()
        for k, t in self._stamps.items():
            stamps.insert((k, t))
        self.smoother.update(self._graph, self._values, stamps)
        self._graph = g.NonlinearFactorGraph()
        self._values = g.Values()
        self._stamps = {}
        m = self.n - 1
        pose = self.smoother.calculateEstimatePose2(self.x(m))
        b = self.smoother.calculateEstimateVector(self.b(self.node_b[m]))
        self.bias = (float(b[0]), float(b[1]))
        self.g_est = np.zeros(2)  # marginalised (no fix for about the window): the next bias starts from its mean
        if self.j_g >= 0 and self.t_node[m] - self.t_g_node < self.p.graph.lag_s:
            try:
                self.g_est = np.asarray(self.smoother.calculateEstimateVector(self.g(self.j_g)), dtype=float)
            except IndexError:  # GTSAM marginalises a key up to a node spacing before the lag
                pass
        for f, node, j, node_t, speed, sigma in self._added:
            pose = self.smoother.calculateEstimatePose2(self.x(node))
            bias = np.asarray(self.smoother.calculateEstimateVector(self.g(j)), dtype=float)
            r = gnss_position_residuals(np.array([[pose.x(), pose.y(), pose.theta()]]), bias[None, :], 0.0,
                                        np.array([[f.east_m, f.north_m]]), self.lever, np.array([speed]),
                                        np.array([node_t - f.t_valid_s]))[0]
            e = math.hypot(r[0], r[1]) / sigma
            k = self.p.graph.robust_k
            self._result(f.t_s, e, k * k / (k * k + e * e) if self.robust is not None else 1.0)  # GTSAM's Cauchy weight
        self._added = []
        cov = self.smoother.marginalCovariance(self.x(m))
        # GTSAM's Pose2 covariance is in the body frame: the horizontal trace is the same in either
        self.estimate = NodeEstimate(t_s=self.t_node[m], east_m=pose.x(), north_m=pose.y(), yaw_rad=pose.theta(),
                                     h_std_m=math.sqrt(max(cov[0, 0] + cov[1, 1], 0.0)),
                                     heading_std_rad=math.sqrt(max(cov[2, 2], 0.0)),
                                     yaw_offset_rps=self.bias[0], wheel_scale=self.bias[1], latency_s=self.latency_s)

    def _result(self, t_s: float, residual_sigma: float, weight: float) -> None:
        results = self.fix_results
        results[t_s] = (residual_sigma, weight)
        if len(results) > MAX_FIX_RESULTS:  # the oldest (dicts keep insertion order): the debugger reads the newest
            del results[next(iter(results))]

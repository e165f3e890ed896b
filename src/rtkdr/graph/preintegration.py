"""Odometry preintegrated between graph nodes (3.1, 3.2), as numpy over the whole drive's steps at once.

Input: the engine's odometry record (:meth:`rtkdr.core.Engine.odometry_record`), one row per speed step:
the 2D distance before the wheel scale (slope-corrected, eq. 2), the yaw-rate integral before the offset,
the turning time (the heading advances only where the yaw rate is fresh and the car moves) and standstill.

At a linearisation offset ``o0`` every step's heading change is ``r_k - o0 tau_k`` (0 where tau_k = 0),
the headings accumulate to ``Theta_k`` and each step moves along its mid-step heading ``psi_k`` (3.2). For a
segment from node a to node b, in node a's frame:

    delta_xy    = R(-Theta_a) sum_k d_k (cos psi_k, sin psi_k)
    delta_theta = Theta_b - Theta_a
    d/do delta_x = sum_k d_k sin phi_k (U_k - T_a),  d/do delta_y = -sum_k d_k cos phi_k (U_k - T_a),
    d/do delta_theta = -(T_b - T_a)

(phi_k = psi_k - Theta_a; T the accumulated turning time, U_k its value at mid-step). All of it from
cumulative sums: one pass, no Python loop over steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rtkdr.core.angles import wrap_pi

POSITION_FLOOR_M = 0.001  # a parked car does not move: zero motion, held to a millimetre
HEADING_FLOOR_RAD = 1e-5  # ... and does not turn (the engine holds the heading at rest)


@dataclass(frozen=True)
class OdometryRecord:
    """The record as arrays, each (K,): t_s, dt_s, dist_m (2D, before scale), yaw_int_rad (raw), turn_s, still."""

    t_s: np.ndarray
    dt_s: np.ndarray
    dist_m: np.ndarray
    yaw_int_rad: np.ndarray
    turn_s: np.ndarray
    still: np.ndarray

    @classmethod
    def from_rows(cls, rows: list[tuple]) -> "OdometryRecord":
        a = np.asarray(rows, dtype=float).reshape(-1, 6)
        return cls(t_s=a[:, 0], dt_s=a[:, 1], dist_m=a[:, 2], yaw_int_rad=a[:, 3], turn_s=a[:, 4], still=a[:, 5] > 0.5)

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass(frozen=True)
class DeadReckoning:
    """The record integrated at offset0_rps and unit scale, from the first step (heading 0, origin): (K,) arrays."""

    offset0_rps: float
    theta_rad: np.ndarray  # heading after each step
    east_m: np.ndarray  # position after each step, DR frame
    north_m: np.ndarray
    turn_s: np.ndarray  # accumulated turning time after each step
    # cumulative sums for the offset Jacobians: of d cos psi * U, d sin psi * U
    cu_m_s: np.ndarray
    su_m_s: np.ndarray


def dead_reckon(rec: OdometryRecord, offset0_rps: float) -> DeadReckoning:
    """3.2 over the whole record at one offset (see the module docstring)."""
    dtheta = np.where(rec.turn_s > 0.0, rec.yaw_int_rad - offset0_rps * rec.turn_s, 0.0)
    theta = np.cumsum(dtheta)
    psi = theta - 0.5 * dtheta
    c = rec.dist_m * np.cos(psi)
    s = rec.dist_m * np.sin(psi)
    turn = np.cumsum(rec.turn_s)
    u = turn - 0.5 * rec.turn_s
    return DeadReckoning(offset0_rps=offset0_rps, theta_rad=theta, east_m=np.cumsum(c), north_m=np.cumsum(s),
                         turn_s=turn, cu_m_s=np.cumsum(c * u), su_m_s=np.cumsum(s * u))


@dataclass(frozen=True)
class Preintegrated:
    """Per segment (M,) from node a to node b: delta (M, 3) [m, m, rad] in node a's frame, its derivative per
    rad/s of offset (M, 3), distance [m], turning time [s], duration [s]."""

    delta: np.ndarray
    d_delta_d_offset: np.ndarray
    dist_m: np.ndarray
    turn_s: np.ndarray
    duration_s: np.ndarray


def preintegrate(dr: DeadReckoning, rec: OdometryRecord, nodes: np.ndarray) -> Preintegrated:
    """Segments between consecutive node steps ``nodes`` (ascending record indices, (M + 1,))."""
    a, b = nodes[:-1], nodes[1:]
    th_a = dr.theta_rad[a]
    ca, sa = np.cos(th_a), np.sin(th_a)
    dx, dy = dr.east_m[b] - dr.east_m[a], dr.north_m[b] - dr.north_m[a]
    delta = np.column_stack([ca * dx + sa * dy, -sa * dx + ca * dy, dr.theta_rad[b] - th_a])
    t_a = dr.turn_s[a]
    # sums over the segment of d cos psi (U - T_a), d sin psi (U - T_a), global frame
    cu = dr.cu_m_s[b] - dr.cu_m_s[a] - t_a * dx
    su = dr.su_m_s[b] - dr.su_m_s[a] - t_a * dy
    # node frame: sum d sin phi (U - T_a) = cos(Ta) su - sin(Ta) cu; sum d cos phi (U - T_a) = cos cu + sin su
    jx = ca * su - sa * cu
    jy = -(ca * cu + sa * su)
    jt = -(dr.turn_s[b] - t_a)
    dist = np.cumsum(np.abs(rec.dist_m))
    dur = np.cumsum(rec.dt_s)
    return Preintegrated(delta=delta, d_delta_d_offset=np.column_stack([jx, jy, jt]), dist_m=dist[b] - dist[a],
                         turn_s=dr.turn_s[b] - t_a, duration_s=dur[b] - dur[a])


def segment_sigmas(pre: Preintegrated, pos_noise_m2_per_m: float, yaw_noise_rps_rt_s: float) -> np.ndarray:
    """(M, 3) 1-sigma of each segment's (along, cross, heading) [m, m, rad]: position random walk per metre
    driven (slip, bumps: ``ekf.pos_noise_m2_per_m``), the yaw-rate white noise integrated over the turning time,
    and the cross-track error it causes over the segment (d^2 var(theta) / 3, a heading walk's mean)."""
    var_th = yaw_noise_rps_rt_s ** 2 * pre.turn_s
    var_along = pos_noise_m2_per_m * pre.dist_m
    var_cross = var_along + pre.dist_m ** 2 * var_th / 3.0
    return np.column_stack([np.sqrt(var_along + POSITION_FLOOR_M ** 2), np.sqrt(var_cross + POSITION_FLOOR_M ** 2),
                            np.sqrt(var_th + HEADING_FLOOR_RAD ** 2)])


def node_steps(t_s: np.ndarray, fix_valid_t_s: np.ndarray, spacing_s: float, max_fix_lag_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Node record indices (ascending, unique): the first step, every ``spacing_s``, the first step at or after
    each fix's valid time, the last step. Also, per fix, its node index into that array (-1: outside the steps,
    or no step within ``max_fix_lag_s`` after it)."""
    k = len(t_s)
    grid = np.flatnonzero(np.diff(np.floor((t_s - t_s[0]) / spacing_s), prepend=-1.0) > 0)
    at_fix = np.searchsorted(t_s, fix_valid_t_s, side="left")
    ok = (at_fix < k) & (fix_valid_t_s >= t_s[0])
    ok[ok] &= t_s[at_fix[ok]] - fix_valid_t_s[ok] <= max_fix_lag_s
    nodes = np.unique(np.concatenate([[0, k - 1], grid, at_fix[ok]]))
    fix_node = np.full(len(fix_valid_t_s), -1)
    fix_node[ok] = np.searchsorted(nodes, at_fix[ok])
    return nodes, fix_node


def along_steps(dr: DeadReckoning, nodes: np.ndarray, node_pose: np.ndarray, offset_rps: np.ndarray,
                scale: np.ndarray) -> np.ndarray:
    """(K, 3) pose after every step: the last node at or before it, carried by the odometry with the bias
    estimated for that node (offset_rps, scale: (N,) per node). node_pose: (N, 3) east_m, north_m, yaw_rad."""
    k = len(dr.theta_rad)
    a = np.searchsorted(nodes, np.arange(k), side="right") - 1
    na = nodes[a]
    th_a = dr.theta_rad[na]
    ca, sa = np.cos(th_a), np.sin(th_a)
    dx, dy = dr.east_m - dr.east_m[na], dr.north_m - dr.north_m[na]
    lx, ly = ca * dx + sa * dy, -sa * dx + ca * dy
    s = scale[a]
    yaw0 = node_pose[a, 2]
    c0, s0 = np.cos(yaw0), np.sin(yaw0)
    east = node_pose[a, 0] + s * (c0 * lx - s0 * ly)
    north = node_pose[a, 1] + s * (s0 * lx + c0 * ly)
    dtheta = dr.theta_rad - th_a - (offset_rps[a] - dr.offset0_rps) * (dr.turn_s - dr.turn_s[na])
    yaw = wrap_pi(yaw0 + dtheta)
    return np.column_stack([east, north, yaw])

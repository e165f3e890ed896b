"""Odometry factor (3.1, 3.2): the wheel distance and the yaw-rate integral preintegrated between two nodes.

The measurement (:class:`rtkdr.graph.preintegration.Preintegrated`, one row) is the motion from node i to
node j in node i's frame, integrated at a yaw-rate offset ``o0`` and unit wheel scale, with its first-order
change per offset (as IMU preintegration corrects for its biases, so the graph is not rebuilt when the
offset moves):

    predicted dx, dy = s (delta_xy + J_o (o - o0)),   predicted dtheta = delta_theta + J_theta (o - o0)
    residual = [R(theta_i)^T (t_j - t_i) - predicted dx, dy ;  wrap(theta_j - theta_i - predicted dtheta)]

with (o, s) the bias node B = (yaw-rate offset [rad/s], wheel scale [1]) that covers node i.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from rtkdr.core.angles import wrap_pi




def odometry_residual(
    pose_i: tuple[float, float, float], pose_j: tuple[float, float, float], bias: tuple[float, float],
    delta: tuple[float, float, float], d_delta_d_offset: tuple[float, float, float], offset0_rps: float,
    tangent: bool = False,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Residual (3,) [m, m, rad] and Jacobians w.r.t. pose_i (3x3), pose_j (3x3), bias (3x2).

    pose_*: (east_m, north_m, yaw_rad); bias: (yaw-rate offset [rad/s], wheel scale [1]); delta: preintegrated
    (dx_m, dy_m, dtheta_rad) in node i's frame at offset0_rps and unit scale; d_delta_d_offset: its derivative
    per rad/s of offset. The pose Jacobians are in the world frame (east, north, yaw), or with ``tangent`` in
    GTSAM's Pose2 tangent (body-frame x, y): the world ones times :func:`~rtkdr.graph.factors.pose2_tangent`,
    written out (R_i^T R_i = I, R_i^T R_j = R(theta_j - theta_i)). Scalar arithmetic: called once per factor
    and linearisation.
    """
    xi, yi, ti = pose_i
    xj, yj, tj = pose_j
    o, s = bias
    jx, jy, jt = d_delta_d_offset
    do = o - offset0_rps
    c, sn = math.cos(ti), math.sin(ti)
    dxw, dyw = xj - xi, yj - yi
    px, py, pt = delta[0] + jx * do, delta[1] + jy * do, delta[2] + jt * do
    e_t = wrap_pi(tj - ti - pt)
    r = np.array([c * dxw + sn * dyw - s * px, -sn * dxw + c * dyw - s * py, e_t])
    d_rx, d_ry = -sn * dxw + c * dyw, -c * dxw - sn * dyw  # d(R_i^T (t_j - t_i)) / d theta_i
    h_b = np.array([[-s * jx, -px], [-s * jy, -py], [-jt, 0.0]])
    if tangent:
        cd, sd = math.cos(tj - ti), math.sin(tj - ti)
        h_i = np.array([[-1.0, 0.0, d_rx], [0.0, -1.0, d_ry], [0.0, 0.0, -1.0]])
        h_j = np.array([[cd, -sd, 0.0], [sd, cd, 0.0], [0.0, 0.0, 1.0]])
    else:
        h_i = np.array([[-c, -sn, d_rx], [sn, -c, d_ry], [0.0, 0.0, -1.0]])
        h_j = np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]])
    return r, [h_i, h_j, h_b]


def _error(delta, d_delta_d_offset, offset0_rps, this, values, jacobians):
    keys = this.keys()
    pi, pj = values.atPose2(keys[0]), values.atPose2(keys[1])
    b = values.atVector(keys[2])
    r, h = odometry_residual((pi.x(), pi.y(), pi.theta()), (pj.x(), pj.y(), pj.theta()), (b[0], b[1]), delta,
                             d_delta_d_offset, offset0_rps, tangent=True)
    if jacobians is not None:
        jacobians[0], jacobians[1], jacobians[2] = h
    return r


def odometry_factor(gtsam, key_i: int, key_j: int, key_bias: int, delta, d_delta_d_offset, offset0_rps: float, sigmas):
    """The GTSAM factor between two poses and the bias node; sigmas (3,) [m, m, rad] in node i's frame."""
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, dtype=float))
    fn = partial(_error, tuple(map(float, delta)), tuple(map(float, d_delta_d_offset)), float(offset0_rps))
    return gtsam.CustomFactor(noise, [key_i, key_j, key_bias], fn)

"""GNSS position factor (3.3's fixes, weighted as the receiver reports them; robust kernel beyond the paper).

A fix stamped ``t_fix`` is the antenna's position at ``t_fix - L`` (L: the receiver's latency, one state for the
drive) plus the receiver's slowly varying error ``g`` (the GNSS bias node) plus white noise. The node sits at the
first speed step at or after that time, ``dt_s = t_node - t_fix`` ahead, so with the antenna's velocity
``v = speed (cos theta, sin theta)`` (a car moves along its heading; the lever arm's own rotation speed is
second order at 0.1 s):

    residual = t + R(theta) l - v (dt_s + L) + g - z       [east_m, north_m]

l: the lever arm (antenna in the vehicle frame, x forward, y left).
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np


EYE2 = np.eye(2)


def gnss_position_residual(
    pose: tuple[float, float, float], bias_m: tuple[float, float], latency_s: float, fix_en_m: tuple[float, float],
    lever_m: tuple[float, float], speed_mps: float, dt_s: float, tangent: bool = False,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Residual (2,) [m] and Jacobians w.r.t. pose (2x3: world frame, or with ``tangent`` GTSAM's Pose2 tangent:
    the position columns times R(theta)), bias (2x2), latency (2x1)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    lx, ly = lever_m
    lag = dt_s + latency_s
    r = np.array([
        x + c * lx - s * ly - speed_mps * c * lag + bias_m[0] - fix_en_m[0],
        y + s * lx + c * ly - speed_mps * s * lag + bias_m[1] - fix_en_m[1],
    ])
    d_th = (-s * lx - c * ly + speed_mps * s * lag, c * lx - s * ly - speed_mps * c * lag)
    if tangent:
        h_pose = np.array([[c, -s, d_th[0]], [s, c, d_th[1]]])
    else:
        h_pose = np.array([[1.0, 0.0, d_th[0]], [0.0, 1.0, d_th[1]]])
    h_lat = np.array([[-speed_mps * c], [-speed_mps * s]])
    return r, [h_pose, EYE2, h_lat]


def _error(fix_en_m, lever_m, speed_mps, dt_s, this, values, jacobians):
    keys = this.keys()
    pose = values.atPose2(keys[0])
    g = values.atVector(keys[1])
    latency = values.atVector(keys[2])[0] if len(keys) > 2 else 0.0
    r, h = gnss_position_residual((pose.x(), pose.y(), pose.theta()), (g[0], g[1]), latency,
                                  fix_en_m, lever_m, speed_mps, dt_s, tangent=True)
    if jacobians is not None:
        for i in range(len(keys)):
            jacobians[i] = h[i]
    return r


def gnss_position_factor(gtsam, key_pose: int, key_bias: int, key_latency: int, fix_en_m, sigmas_m, lever_m,
                         speed_mps: float, dt_s: float, robust):
    """The GTSAM factor of one fix; sigmas_m (2,) the white part's east/north 1-sigma [m]; robust: an
    m-estimator (gtsam.noiseModel.mEstimator.*) or None for least squares. key_latency None: the latency is
    not a state (the causal graph takes the clock regression's, 3.3): dt_s is then from the fix's valid time."""
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas_m, dtype=float))
    if robust is not None:
        noise = gtsam.noiseModel.Robust.Create(robust, noise)
    fn = partial(_error, (float(fix_en_m[0]), float(fix_en_m[1])), (float(lever_m[0]), float(lever_m[1])),
                 float(speed_mps), float(dt_s))
    keys = [key_pose, key_bias] if key_latency is None else [key_pose, key_bias, key_latency]
    return gtsam.CustomFactor(noise, keys, fn)


def gnss_position_residuals(pose: np.ndarray, bias_m: np.ndarray, latency_s: float, fix_en_m: np.ndarray,
                            lever_m: tuple[float, float], speed_mps: np.ndarray, dt_s: np.ndarray) -> np.ndarray:
    """:func:`gnss_position_residual` for many fixes at once: pose (F, 3), bias_m (F, 2), fix_en_m (F, 2),
    speed_mps, dt_s (F,) -> (F, 2) [m] (the robust weights are computed from these)."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    lag = dt_s + latency_s
    lx, ly = lever_m
    east = pose[:, 0] + c * lx - s * ly - speed_mps * c * lag + bias_m[:, 0] - fix_en_m[:, 0]
    north = pose[:, 1] + s * lx + c * ly - speed_mps * s * lag + bias_m[:, 1] - fix_en_m[:, 1]
    return np.column_stack([east, north])

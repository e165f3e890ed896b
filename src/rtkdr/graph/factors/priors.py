"""Priors: what is known before the drive (a calibration file's values, or the cold-start spreads of
``[ekf]``: yaw-rate offsets of +/-1 deg/s, wheel scale +/-3 %, latency +/-0.1 s) and the slow walks of the
odometry bias between its nodes."""

from __future__ import annotations

import math

import numpy as np


def bias_prior_factor(gtsam, key_bias: int, offset_rps: float, offset_std_rps: float, scale: float, scale_std: float):
    return gtsam.PriorFactorVector(key_bias, np.array([offset_rps, scale]),
                                   gtsam.noiseModel.Diagonal.Sigmas(np.array([offset_std_rps, scale_std])))


def bias_walk_factor(gtsam, key_i: int, key_j: int, dt_s: float, offset_walk_rps_rt_s: float, scale_walk_rt_s: float):
    """Random walks: offset [rad/s per sqrt(s)], scale [per sqrt(s)] over dt_s."""
    r = math.sqrt(dt_s)
    return gtsam.BetweenFactorVector(key_i, key_j, np.zeros(2),
                                     gtsam.noiseModel.Diagonal.Sigmas(np.array([offset_walk_rps_rt_s * r, scale_walk_rt_s * r])))


def latency_prior_factor(gtsam, key_latency: int, latency_s: float, std_s: float):
    return gtsam.PriorFactorVector(key_latency, np.array([latency_s]), gtsam.noiseModel.Isotropic.Sigma(1, std_s))


def gnss_bias_prior_factor(gtsam, key_bias: int, sigma_m: float):
    return gtsam.PriorFactorVector(key_bias, np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, max(sigma_m, 1e-6)))

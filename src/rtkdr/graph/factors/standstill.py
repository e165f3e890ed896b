"""Standstill: at rest the yaw-rate sensor reads its own offset (beyond the paper; 3.4.1 learns it only while
driving). The zero motion itself is in the odometry factor: a segment at rest has zero preintegrated motion
with the noise floor of :func:`rtkdr.graph.preintegration.segment_sigmas`.

The mean raw yaw rate over ``still_s`` seconds at rest is a measurement of the offset with the sensor's white
noise averaged: sigma = yaw_noise / sqrt(still_s), floored for engine vibration.
"""

from __future__ import annotations

import math

import numpy as np

VIBRATION_FLOOR_RPS = math.radians(0.01)  # an idling engine shakes a MEMS yaw-rate sensor by ~0.01 deg/s


def offset_at_rest_factor(gtsam, key_bias: int, mean_rate_rps: float, still_s: float, yaw_noise_rps_rt_s: float):
    """A prior on the bias node's offset (its scale left free)."""
    sigma = math.hypot(yaw_noise_rps_rt_s / math.sqrt(still_s), VIBRATION_FLOOR_RPS)
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([sigma, 1e6]))
    return gtsam.PriorFactorVector(key_bias, np.array([mean_rate_rps, 1.0]), noise)

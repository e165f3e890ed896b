"""GNSS velocity factors: the receiver's course and speed over ground (NMEA RMC/VTG, UBX NAV-PVT velocity).

A receiver measures its velocity from the carriers' Doppler shifts, not from its positions, so in a street
canyon the velocity stays metre-per-second-accurate while the position is biased by metres (u-blox M8/F9
datasheets: velocity 0.05 m/s). Two factors per fix that has them:

- course: the antenna's direction of travel. At the rear-axle centre a car moves along its heading (no side
  slip in the kinematic model of a car's rear axle); the antenna, ``l`` ahead and left of it, adds
  ``omega x l``: velocity in the body frame ``(v - omega l_y, omega l_x)``, so

      residual = wrap(yaw + atan2(omega l_x, v - omega l_y) - course)      [rad]

  with sigma = hypot(speed std / v, floor): a Doppler speed error turns the course by that angle;
- speed: ``residual = s v_raw - v_gnss`` [m/s] against the wheel scale ``s`` of the odometry bias node, with
  ``v_raw`` the wheels' speed before the scale (the along-track part of the antenna's speed; the lever arm's
  ``omega l_y`` is second order at the speeds where the factor is used).
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from rtkdr.core.angles import wrap_pi


def course_residual(yaw_rad: float, course_rad: float, speed_mps: float, yaw_rate_rps: float,
                    lever_m: tuple[float, float]) -> tuple[float, float]:
    """(residual [rad], d residual / d yaw [1]); course_rad: grid yaw of the antenna's travel."""
    lx, ly = lever_m
    slip = math.atan2(yaw_rate_rps * lx, speed_mps - yaw_rate_rps * ly)
    return wrap_pi(yaw_rad + slip - course_rad), 1.0


def speed_residual(scale: float, raw_speed_mps: float, gnss_speed_mps: float) -> tuple[float, float]:
    """(residual [m/s], d residual / d scale [m/s])."""
    return scale * raw_speed_mps - gnss_speed_mps, raw_speed_mps


def _course_error(course_rad, speed_mps, yaw_rate_rps, lever_m, this, values, jacobians):
    pose = values.atPose2(this.keys()[0])
    r, d = course_residual(pose.theta(), course_rad, speed_mps, yaw_rate_rps, lever_m)
    if jacobians is not None:
        jacobians[0] = np.array([[0.0, 0.0, d]])  # the Pose2 tangent's heading is the world yaw's
    return np.array([r])


def _speed_error(raw_speed_mps, gnss_speed_mps, this, values, jacobians):
    b = values.atVector(this.keys()[0])
    r, d = speed_residual(b[1], raw_speed_mps, gnss_speed_mps)
    if jacobians is not None:
        jacobians[0] = np.array([[0.0, d]])
    return np.array([r])


def course_factor(gtsam, key_pose: int, course_rad: float, speed_mps: float, yaw_rate_rps: float, lever_m, sigma_rad: float,
                  robust):
    noise = gtsam.noiseModel.Isotropic.Sigma(1, sigma_rad)
    if robust is not None:
        noise = gtsam.noiseModel.Robust.Create(robust, noise)
    fn = partial(_course_error, float(course_rad), float(speed_mps), float(yaw_rate_rps), (float(lever_m[0]), float(lever_m[1])))
    return gtsam.CustomFactor(noise, [key_pose], fn)


def speed_factor(gtsam, key_bias: int, raw_speed_mps: float, gnss_speed_mps: float, sigma_mps: float, robust):
    noise = gtsam.noiseModel.Isotropic.Sigma(1, sigma_mps)
    if robust is not None:
        noise = gtsam.noiseModel.Robust.Create(robust, noise)
    return gtsam.CustomFactor(noise, [key_bias], partial(_speed_error, float(raw_speed_mps), float(gnss_speed_mps)))

"""A plain dead-reckoning integrator, independent of how the simulator made its truth.

The simulator builds the truth analytically along arc length (road
geometry, exact S-curve motion). This module only sees time series, like an
estimator would, so the tests that integrate the sensors back to the truth
check the sensor generation from the outside.

Scheme per step k -> k+1 (time steps ``dt``)::

    yaw_{k+1}   = yaw_k + dt (w_k + w_{k+1}) / 2                 (trapezoid)
    d           = dt (u_k + u_{k+1}) / 2 * cos(slope_mid)        (trapezoid, projected to the plane)
    east_{k+1}  = east_k + d cos((yaw_k + yaw_{k+1}) / 2)        (mid-heading)
    north_{k+1} = north_k + d sin((yaw_k + yaw_{k+1}) / 2)

with ``w`` the heading rate [rad/s] and ``u`` the signed speed along the nose
[m/s]: a negative ``u`` moves the car backwards along its heading.
"""

from __future__ import annotations

import numpy as np


def dead_reckon(t_s: np.ndarray, speed_mps: np.ndarray, heading_rate_rps: np.ndarray, east0_m: float, north0_m: float,
                yaw0_rad: float, slope_rad: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate (n,) samples to (east_m, north_m, yaw_rad), each (n,), grid frame, yaw from grid east CCW.

    ``slope_rad`` (n,) projects the rolled distance onto the plane (None = level).
    """
    t_s = np.asarray(t_s, dtype=float)
    dt = np.diff(t_s)
    w = np.asarray(heading_rate_rps, dtype=float)
    u = np.asarray(speed_mps, dtype=float)
    yaw = yaw0_rad + np.concatenate([[0.0], np.cumsum(0.5 * dt * (w[1:] + w[:-1]))])
    step = 0.5 * dt * (u[1:] + u[:-1])
    if slope_rad is not None:
        slope = np.asarray(slope_rad, dtype=float)
        step = step * np.cos(0.5 * (slope[1:] + slope[:-1]))
    mid_yaw = 0.5 * (yaw[1:] + yaw[:-1])
    east = east0_m + np.concatenate([[0.0], np.cumsum(step * np.cos(mid_yaw))])
    north = north0_m + np.concatenate([[0.0], np.cumsum(step * np.sin(mid_yaw))])
    return east, north, yaw

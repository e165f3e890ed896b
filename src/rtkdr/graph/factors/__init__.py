"""One factor per sensor (docs/architecture.md "Adding a sensor"): each module has a pure residual function with
analytic Jacobians (pose blocks in the world frame, or written out in GTSAM's Pose2 tangent: :func:`pose2_tangent`
relates the two) and a GTSAM :class:`gtsam.CustomFactor` wrapper."""

from __future__ import annotations

import math

import numpy as np


def pose2_tangent(yaw_rad: float) -> np.ndarray:
    """(3, 3) d(world x, y, theta) / d(GTSAM's Pose2 tangent): the tangent's x, y are in the body frame."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

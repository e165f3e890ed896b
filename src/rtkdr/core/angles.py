"""Angle helpers: wrapping and the grid-yaw <-> compass-heading edge conversion."""

from __future__ import annotations

import math
from typing import Final

TWO_PI: Final = 2.0 * math.pi
HALF_PI: Final = 0.5 * math.pi


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi) [rad]."""
    return (angle_rad + math.pi) % TWO_PI - math.pi


def compass_deg_from_yaw(yaw_rad: float) -> float:
    """Grid yaw (from grid east, counter-clockwise) [rad] -> grid compass heading [deg], [0, 360)."""
    heading = math.degrees(HALF_PI - yaw_rad) % 360.0
    return 0.0 if heading >= 360.0 else heading  # -1e-17 % 360 rounds to 360.0


def yaw_from_compass_deg(heading_deg: float) -> float:
    """Compass heading (clockwise from north) [deg] -> grid yaw [rad], wrapped to [-pi, pi)."""
    return wrap_pi(HALF_PI - math.radians(heading_deg))

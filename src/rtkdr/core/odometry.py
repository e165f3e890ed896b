"""3.2's odometry: the pure dead-reckoning pose, never corrected by GNSS, and its recent history.

The interval-DR increments of 3.3 are differences of this pose between two GNSS
epochs; a fix is placed in time by interpolating the history at its time of
validity. Plane frame, grid yaw (package docstring).
"""

from __future__ import annotations

import math

from rtkdr.core.dr import OdoPose, PoseHistory, dr_step


class Odometry:
    """The odometry pose now (east_m, north_m, yaw_rad), the distance driven and climbed, and the history."""

    __slots__ = ("east_m", "north_m", "yaw_rad", "dist_m", "climb_m", "history")

    def __init__(self, history_len: int):
        self.east_m = self.north_m = self.yaw_rad = 0.0
        self.dist_m = 0.0  # cumulative |distance| [m]
        self.climb_m = 0.0  # cumulative height change from the wheels and the slope [m]
        self.history = PoseHistory(history_len)

    def start(self, t_s: float) -> None:
        """The first speed-sensor step: the origin of the odometry frame."""
        self.history.append(OdoPose(t_s, 0.0, 0.0, 0.0, 0.0, 0.0))

    def step(self, t_s: float, dist_m: float, dist_2d_m: float, slope_rad: float, dyaw_rad: float) -> None:
        """Advance by one DR step: ``dist_m`` along the road (signed), ``dist_2d_m`` of it in the plane (eq. 2)."""
        self.climb_m += dist_m * math.sin(slope_rad)
        self.dist_m += abs(dist_m)
        self.east_m, self.north_m, self.yaw_rad = dr_step(self.east_m, self.north_m, self.yaw_rad, dist_2d_m, dyaw_rad)
        self.history.append(OdoPose(t_s, self.east_m, self.north_m, self.yaw_rad, self.dist_m, self.climb_m))

    def at(self, t_s: float) -> OdoPose | None:
        """The odometry pose at ``t_s`` (interpolated), None outside the history."""
        return self.history.at(t_s)

    def since(self, odo: OdoPose, yaw_now_fused_rad: float) -> tuple[float, float]:
        """Displacement from the odometry pose ``odo`` to now, rotated into the fused frame (east_m, north_m)."""
        rot = yaw_now_fused_rad - self.yaw_rad
        de, dn = self.east_m - odo.east_m, self.north_m - odo.north_m
        c, s = math.cos(rot), math.sin(rot)
        return c * de - s * dn, s * de + c * dn

    def yaw_at_epoch(self, yaw_now_rad: float, odo: OdoPose) -> float:
        """A heading now carried back to the time of ``odo`` by the odometry's turn since [rad]."""
        return yaw_now_rad - (self.yaw_rad - odo.yaw_rad)

    def yaw_now(self, yaw_at_epoch_rad: float, odo: OdoPose) -> float:
        """A heading at the time of ``odo`` carried forward to now by the odometry's turn since [rad]."""
        return yaw_at_epoch_rad + (self.yaw_rad - odo.yaw_rad)

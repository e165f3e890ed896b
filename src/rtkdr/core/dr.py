"""Paper 3.2: real-time dead reckoning and the interval-DR increments.

Poses are (east_m, north_m, yaw_rad) in the plane, yaw from grid east,
counter-clockwise. An increment (dx_m, dy_m, dyaw_rad) is a displacement in
the vehicle frame of its start pose (x forward, y left) plus the heading
change; increments compose exactly, whatever heading they are replayed from.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import deque
from operator import attrgetter
from typing import Final, NamedTuple


def dr_step(east_m: float, north_m: float, yaw_rad: float, dist_2d_m: float, dyaw_rad: float) -> tuple[float, float, float]:
    """One DR step: move ``dist_2d_m`` along the mid-step heading, then turn by ``dyaw_rad``.

    The mid-step heading makes a constant-rate arc exact to second order.
    Returns the new (east_m, north_m, yaw_rad); yaw is not wrapped (continuous).
    """
    yaw_mid = yaw_rad + 0.5 * dyaw_rad
    return east_m + dist_2d_m * math.cos(yaw_mid), north_m + dist_2d_m * math.sin(yaw_mid), yaw_rad + dyaw_rad


class YawRateIntegral:
    """The running integral of the yaw rate [rad] from asynchronous samples: 3.2's heading sum, trapezoidal.

    Between two samples the rate is linear (the trapezoid); past the newest sample it is held. A DR step's
    heading change is the difference of :meth:`at` at its two ends, so the steps add up to exactly the
    integral of the samples: a step taken before the sample closing it arrived (held rate) is made good by
    the next one. A gap longer than ``max_gap_s`` is held at the older rate, not bridged by a trapezoid.

    Why beyond the paper (docs/algorithm.md, 3.2): ``(yawRate_k - offset) * dt`` with the newest rate is a
    rectangle that leads the heading by half a sample period times the change of rate. At 5 Hz CAN that is
    0.5 deg on entering a 5 deg/s curve, metres of lateral error by the curve's end; at 50 Hz a tenth of it.
    """

    __slots__ = ("area_rad", "t_s", "rate_rps")

    def __init__(self) -> None:
        self.area_rad = 0.0  # the integral up to t_s
        self.t_s = math.nan  # time of the newest sample (nan: none yet)
        self.rate_rps = 0.0  # the newest sample's rate

    def add(self, t_s: float, rate_rps: float, max_gap_s: float) -> None:
        """A yaw-rate sample [rad/s] at ``t_s`` [s], newer than the previous one."""
        if self.t_s == self.t_s:  # not nan: there is a previous sample
            dt = t_s - self.t_s
            if 0.0 < dt <= max_gap_s:
                self.area_rad += 0.5 * (self.rate_rps + rate_rps) * dt
            else:
                self.area_rad += self.rate_rps * dt
        self.t_s = t_s
        self.rate_rps = rate_rps

    def at(self, t_s: float) -> float:
        """The integral [rad] up to ``t_s`` (the newest rate held past its sample; 0 before any sample)."""
        if self.t_s != self.t_s:
            return 0.0
        return self.area_rad + self.rate_rps * (t_s - self.t_s)


class Increment(NamedTuple):
    """Interval-DR increment between two GNSS epochs, in the start pose's vehicle frame."""

    dx_m: float
    dy_m: float
    dyaw_rad: float


def relative_increment(e0: float, n0: float, yaw0: float, e1: float, n1: float, yaw1: float) -> Increment:
    """The increment that takes pose 0 to pose 1 (both in the same plane frame)."""
    de, dn = e1 - e0, n1 - n0
    c, s = math.cos(yaw0), math.sin(yaw0)
    return Increment(c * de + s * dn, -s * de + c * dn, yaw1 - yaw0)


def compose(east_m: float, north_m: float, yaw_rad: float, inc: Increment) -> tuple[float, float, float]:
    """Apply an increment to a pose: the pose the increment leads to."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return east_m + c * inc.dx_m - s * inc.dy_m, north_m + s * inc.dx_m + c * inc.dy_m, yaw_rad + inc.dyaw_rad


def replay_increments(east_m: float, north_m: float, yaw_rad: float, increments: list[Increment]) -> tuple[float, float, float]:
    """Interval DR (Fig. 4): from a past epoch's pose, replay the stored increments up to now."""
    for inc in increments:
        east_m, north_m, yaw_rad = compose(east_m, north_m, yaw_rad, inc)
    return east_m, north_m, yaw_rad


class OdoPose:
    """Pure-DR (odometry) pose at a time: never corrected by GNSS.

    dist_m: cumulative |distance| driven; climb_m: cumulative height change
    from wheel distance x sin(slope). Built by position, read by name.

    A class with slots, not a NamedTuple: compiled (rtkdr.compiled), its fields are C doubles read in place,
    where a NamedTuple's constructor and each field read by name were Python calls.
    """

    __slots__ = ("t_s", "east_m", "north_m", "yaw_rad", "dist_m", "climb_m")

    def __init__(self, t_s: float, east_m: float, north_m: float, yaw_rad: float, dist_m: float, climb_m: float):
        self.t_s = t_s
        self.east_m = east_m
        self.north_m = north_m
        self.yaw_rad = yaw_rad
        self.dist_m = dist_m
        self.climb_m = climb_m

    def __repr__(self) -> str:
        return (f"OdoPose(t_s={self.t_s!r}, east_m={self.east_m!r}, north_m={self.north_m!r}, yaw_rad={self.yaw_rad!r}, "
                f"dist_m={self.dist_m!r}, climb_m={self.climb_m!r})")


_POSE_TIME: Final = attrgetter("t_s")


class PoseHistory:
    """Bounded ring of recent odometry poses, to place GNSS fixes in time."""

    __slots__ = ("_poses",)

    def __init__(self, max_len: int):
        self._poses: deque[OdoPose] = deque(maxlen=max_len)

    def append(self, pose: OdoPose) -> None:
        self._poses.append(pose)

    def __len__(self) -> int:
        return len(self._poses)

    def latest(self) -> OdoPose:
        return self._poses[-1]

    def at(self, t_s: float) -> OdoPose | None:
        """The pose at ``t_s``, linearly interpolated; None if older than the history or newer than the last pose."""
        poses = self._poses
        if not poses or t_s > poses[-1].t_s or t_s < poses[0].t_s:
            return None
        # the pair (i - 1, i), i in [1, n - 1], with the last pose at or before t_s as its first; the times strictly
        # increase (the odometry appends after each positive step), so a bisection finds it (a scan from the end cost
        # ~40,000 instructions for a fix a second old, compiled)
        i = min(bisect_right(poses, t_s, key=_POSE_TIME), len(poses) - 1)
        if i < 1 or math.isnan(t_s):
            return poses[0]
        p0, p1 = poses[i - 1], poses[i]
        span = p1.t_s - p0.t_s
        w = (t_s - p0.t_s) / span if span > 0 else 1.0
        return OdoPose(
            t_s,
            p0.east_m + w * (p1.east_m - p0.east_m),
            p0.north_m + w * (p1.north_m - p0.north_m),
            p0.yaw_rad + w * (p1.yaw_rad - p0.yaw_rad),
            p0.dist_m + w * (p1.dist_m - p0.dist_m),
            p0.climb_m + w * (p1.climb_m - p0.climb_m),
        )

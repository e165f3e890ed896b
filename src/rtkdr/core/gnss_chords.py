"""GNSS chords: what the fixes say about the car's speed, beside the odometry.

Two uses of the same chords (beyond the paper, issue 11):

* the chord speed over about ``monitor.clock_window_s`` is the reference a bridged step runs at when the
  speed sensor is silent, and the fix-to-fix speed is the dropout check's witness;
* a fix's chord against the odometry's chord between the same two times is one pair of the clock-offset
  regression (``ClockOffsetMonitor``: a late GNSS clock reads as a speed difference under acceleration).

Plane frame, SI; a fix's time is its time of validity (stamp minus the latency in use).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Callable, Final

from rtkdr.core.monitor import ClockOffsetMonitor, Limits
from rtkdr.core.odometry import Odometry
from rtkdr.core.types import GnssPosition

NAN: Final = math.nan
MAX_PENDING_FIXES: Final = 32  # fixes waiting for the speed sensor to pass their time


class GnssChords:
    """The recent fixes' chord speeds and the fixes waiting to be paired with the odometry's chords."""

    __slots__ = ("lim", "clockmon", "_pos_fixes", "_recent", "_speed", "_speed_t", "_step_speed", "_step_t",
                 "_queue", "_bases")

    def __init__(self, lim: Limits, clockmon: ClockOffsetMonitor, pos_fixes: frozenset[int]):
        self.lim = lim
        self.clockmon = clockmon
        self._pos_fixes = pos_fixes
        self._recent: deque[tuple[float, float, float]] = deque(maxlen=MAX_PENDING_FIXES)  # (t, e, n): chord speeds
        self._speed = NAN  # GNSS chord speed over ~monitor.clock_window_s [m/s]
        self._speed_t = -math.inf
        self._step_speed = NAN  # fix-to-fix GNSS speed (the dropout check's witness) [m/s]
        self._step_t = -math.inf
        self._queue: deque[GnssPosition] = deque(maxlen=MAX_PENDING_FIXES)  # fixes waiting for the clock check
        self._bases: deque = deque(maxlen=MAX_PENDING_FIXES)  # (t stamp, east, north, odometry pose)

    def last_position(self) -> tuple[float, float] | None:
        """(east_m, north_m) of the newest position fix, None before the first."""
        return self._recent[-1][1:] if self._recent else None

    def add(self, g: GnssPosition, t_fix: float, max_epoch_gap_s: float) -> None:
        """A fix on time (``t_fix`` its time of validity [s]): a position fix joins the chord speeds; every fix
        waits for the clock check."""
        if g.fix in self._pos_fixes:
            self._chord_speed(t_fix, g.east_m, g.north_m, max_epoch_gap_s)
        self._queue.append(g)

    def _chord_speed(self, t_fix: float, east_m: float, north_m: float, max_epoch_gap_s: float) -> None:
        """GNSS speed over about monitor.clock_window_s (the chord of the fixes): the bridged speed's reference."""
        recent = self._recent
        window = self.lim.cfg.clock_window_s
        while recent and t_fix - recent[0][0] > 2.0 * window:
            recent.popleft()
        base = None
        for item in recent:
            if t_fix - item[0] >= window:
                base = item
        if recent and 0 < t_fix - recent[-1][0] <= max_epoch_gap_s:
            last = recent[-1]
            self._step_speed = math.hypot(east_m - last[1], north_m - last[2]) / (t_fix - last[0])
            self._step_t = t_fix
        recent.append((t_fix, east_m, north_m))
        if base is not None:
            self._speed = math.hypot(east_m - base[1], north_m - base[2]) / (t_fix - base[0])
            self._speed_t = t_fix

    def speed(self, t: float, timeout_s: float) -> float:
        """The chord speed [m/s] if it is at most ``timeout_s`` old at ``t``, else nan."""
        return self._speed if t - self._speed_t <= timeout_s else NAN

    def step_speed(self, t: float, timeout_s: float) -> float:
        """The fix-to-fix speed [m/s] if it is at most ``timeout_s`` old at ``t``, else nan."""
        return self._step_speed if t - self._step_t <= timeout_s else NAN

    def clock_check(self, t_now: float, odometry: Odometry, latency_s: float, on_pair: Callable[[], None]) -> None:
        """Fixes the speed sensor has passed: GNSS chord speed vs odometry chord speed -> clock-offset regression.
        ``on_pair`` is called after each pair the regression takes."""
        cfg = self.lim.cfg
        queue, bases = self._queue, self._bases
        while queue and queue[0].t_s - latency_s <= t_now:
            g = queue.popleft()
            odo = odometry.at(g.t_s - latency_s)
            if odo is None or g.fix not in self._pos_fixes:
                continue
            while bases and g.t_s - bases[0][0] > 2.0 * cfg.clock_window_s:
                bases.popleft()
            base = None
            for item in bases:
                if g.t_s - item[0] >= cfg.clock_window_s:
                    base = item
            bases.append((g.t_s, g.east_m, g.north_m, odo))
            if base is None:
                continue
            # both ends of the chord at the latency in use now (it may have changed since the base was stored)
            b = odometry.at(base[0] - latency_s)
            if b is None:
                continue
            dt = g.t_s - base[0]
            v_wheel = math.hypot(odo.east_m - b.east_m, odo.north_m - b.north_m) / dt
            v_gnss = math.hypot(g.east_m - base[1], g.north_m - base[2]) / dt
            if v_wheel >= cfg.alt_min_speed_mps and abs(v_wheel - v_gnss) <= cfg.clock_max_residual_mps:
                self.clockmon.add(0.5 * (g.t_s + base[0]) - latency_s, v_wheel, v_gnss, self.lim)
                on_pair()

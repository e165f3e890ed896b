"""Fixes that arrive while the CAN bus is silent: held, and dropped when the silence turns out to be a gap.

The engine places a fix against dead reckoning at the fix's time. While the
bus is silent there is none: when the frames resume, the first wheel step
spans the whole silence and every fix of it would be compared with a straight
line interpolated across that one step. Measured on the bundled drive (CAN
silent 5 s from 30 s, fixes going on): the wheel scale and the yaw-rate
offset learned from those fixes moved (scale 1.0070 -> 1.0083, offset -0.41 ->
-0.42 deg/s), the track ran 2.3 m off for 8 s and 0.7 m off 20 s later, and
``--save-calib`` stored it.

So a fix stamped more than ``gap_s`` after the newest bus time is held back
from the engine. When a frame comes: if the bus time jumped by more than
``gap_s`` (a gap), the held fixes stamped before the resumed frame are
dropped (counted; they have no dead reckoning to be placed by), the rest
released; otherwise all are released in order. The record holds only what
the engine got, so a replay agrees. Heartbeats still carry the newest fix.
Measured at seven gap times (docs/live.md): mean 0.40 m off the
uninterrupted track with the rule, 0.62 m without; it removes the large
failures (1.50 -> 0.11 m at 30 s) and costs up to 0.15 m where the gap's
fixes happened to help.
"""

from __future__ import annotations

import math
from collections import deque

from rtkdr.core.types import GnssFix

MAX_HELD_FIXES = 1200  # 2 min at 10 Hz; older held fixes are dropped (counted) beyond it


class CanGapGuard:
    """``fix(g)``: the fixes to feed now; ``frame(t_s)``: a CAN frame's bus time -> the fixes released by it."""

    def __init__(self, gap_s: float):
        self.gap_s = gap_s
        self.bus_t = -math.inf  # newest bus time seen
        self.held: deque[GnssFix] = deque()
        self.dropped = 0  # fixes dropped: stamped inside a CAN gap
        self.overflow = 0  # fixes dropped: more than MAX_HELD_FIXES held
        self.gaps = 0

    def fix(self, g: GnssFix) -> list[GnssFix]:
        if self.gap_s <= 0 or self.bus_t == -math.inf:
            return [g]  # no bus (yet): nothing to judge by
        if self.held or g.t_s - self.bus_t > self.gap_s:
            self.held.append(g)
            if len(self.held) > MAX_HELD_FIXES:
                self.held.popleft()
                self.overflow += 1
            return []
        return [g]

    def frame(self, t_s: float) -> list[GnssFix]:
        prev, self.bus_t = self.bus_t, max(self.bus_t, t_s)
        if not self.held:
            return []
        if t_s - prev > self.gap_s:  # the bus was silent: the fixes of the silence have no dead reckoning
            self.gaps += 1
            keep = [g for g in self.held if g.t_s >= t_s]
            self.dropped += len(self.held) - len(keep)
            self.held.clear()
            return keep
        if any(g.t_s - self.bus_t > self.gap_s for g in self.held):
            # still far behind the fixes (the bus catches up with a backlog): keep waiting
            out = [g for g in self.held if g.t_s - self.bus_t <= self.gap_s]
            for _ in out:
                self.held.popleft()
            return out
        out = list(self.held)
        self.held.clear()
        return out

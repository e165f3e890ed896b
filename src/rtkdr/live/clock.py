"""Clocks for the live loop.

The loop needs a monotonic "now" for its timeouts (a CAN bus silent for
``silence_timeout_s``, the status age of each source) and file sources need to
pace a log at real time (or ``speed`` times faster). Both go through a
:class:`Clock` so tests can control time instead of sleeping:

* :class:`RealClock` -- ``time.monotonic``; ``sleep`` waits on an Event so a stop wakes it.
* :class:`ManualClock` -- time moves only when the test calls ``advance``; ``sleep``
  returns once the clock has been advanced far enough (or the stop event is set).

Sample times (``t_s``, UTC) are never taken from these clocks: they come from the
data (receiver UTC, CAN bus timestamps). The clock only decides *when* things happen.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol

SLEEP_SLICE_S = 0.05  # a sleeping file source re-checks the stop event at least this often


class Clock(Protocol):
    def monotonic(self) -> float: ...

    def sleep(self, dt_s: float, stop: threading.Event) -> bool:
        """Wait ``dt_s``; False if ``stop`` was set meanwhile."""
        ...


class RealClock:
    def monotonic(self) -> float:
        return time.monotonic()

    def sleep(self, dt_s: float, stop: threading.Event) -> bool:
        if dt_s > 0:
            stop.wait(dt_s)
        return not stop.is_set()


class ManualClock:
    """A clock the test drives: ``advance(dt)`` moves it; sleepers wake when their time has come."""

    def __init__(self, start_s: float = 0.0):
        self._now = start_s
        self._cond = threading.Condition()

    def monotonic(self) -> float:
        with self._cond:
            return self._now

    def advance(self, dt_s: float) -> None:
        with self._cond:
            self._now += dt_s
            self._cond.notify_all()

    def sleep(self, dt_s: float, stop: threading.Event) -> bool:
        with self._cond:
            until = self._now + dt_s
            while self._now < until and not stop.is_set():
                self._cond.wait(SLEEP_SLICE_S)  # bounded: a stop is seen within a slice
        return not stop.is_set()


class Pacer:
    """Paces a log on a clock: sample time ``t_s`` is released at ``anchor + (t_s - t0) / speed``.

    One pacer is shared by the file sources of a session so a GNSS log and a CAN
    log replay against the same anchor (the first sample either of them sees).
    ``speed = 0`` means "as fast as possible" (no waiting).
    """

    def __init__(self, clock: Clock, speed: float = 1.0):
        if speed < 0:
            raise ValueError("speed must be >= 0 (0 = as fast as possible)")
        self.clock = clock
        self.speed = speed
        self._lock = threading.Lock()
        self._anchor: tuple[float, float] | None = None  # (t_s of the first sample, clock time then)

    def wait_until(self, t_s: float, stop: threading.Event) -> bool:
        """Block until sample time ``t_s`` is due; False if stopped."""
        if self.speed == 0:
            return not stop.is_set()
        with self._lock:
            if self._anchor is None:
                self._anchor = (t_s, self.clock.monotonic())
            t0, c0 = self._anchor
        due = c0 + (t_s - t0) / self.speed
        while True:
            wait = due - self.clock.monotonic()
            if wait <= 0:
                return not stop.is_set()
            if not self.clock.sleep(min(wait, SLEEP_SLICE_S), stop):
                return False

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

import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from enum import Enum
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


HOST_CLOCK_WINDOW = 15  # fixes whose lag the median is taken over
HOST_CLOCK_MIN_FIXES = 4  # lags needed before the host clock is judged (the first fixes wait for it)
HOST_CLOCK_HOLD_FIXES = 8  # fixes held back from the engine at most while the host clock is unknown
HOST_CLOCK_MAX_SPREAD_S = 0.15  # median absolute deviation of the lags above this: no verdict (the bus is jittery)


class HostClockState(str, Enum):
    """What the check knows about the host (CAN bus) clock against the receiver's UTC."""

    UNKNOWN = "unknown"  # not enough fixes with a live bus yet, or no CAN
    OK = "ok"  # the lag is within what the engine absorbs (a receiver's own 20-100 ms)
    CORRECTED = "corrected"  # off by more; fix times are moved onto the bus clock by ``correction_s``
    OFF = "off"  # off by more and not corrected (``correct=False``): outputs are marked untrusted


@dataclass(frozen=True)
class HostClockVerdict:
    state: HostClockState
    lag_s: float  # median of bus time at a fix's arrival minus the fix's time, before correction [s]
    correction_s: float  # added to every fix time (0 unless corrected) [s]
    message: str  # said once when the state or the correction changes ('' otherwise)


class HostClockCheck:
    """The host clock against the receiver's UTC, measured from the data alone.

    CAN frames carry the host's clock (SocketCAN stamps them with the kernel's
    receive time), fixes the receiver's UTC. When a fix arrives, the newest bus
    time the loop has seen is "now" on the host clock; ``bus_now - fix.t_s`` is
    the receiver's latency (20-100 ms) plus the host clock's offset. The median
    of the last ``HOST_CLOCK_WINDOW`` lags is robust to a late epoch or a bus
    burst; a lag beyond ``tolerance_s`` (either sign) is more than the engine's
    latency estimate absorbs quickly. Then, with ``correct``, fix times get
    ``+lag`` (the receiver's own latency stays, which the engine learns), else
    the verdict is OFF and the outputs say so. The lags after a correction are
    judged again (a host clock stepped by NTP mid-drive is followed).
    """

    def __init__(self, tolerance_s: float = 0.25, correct: bool = True):
        self.tolerance_s = tolerance_s
        self.correct = correct
        self._lags: deque[float] = deque(maxlen=HOST_CLOCK_WINDOW)
        self.verdict = HostClockVerdict(HostClockState.UNKNOWN, math.nan, 0.0, "")
        self.n_measured = 0
        self.last_lag_s = math.nan  # the newest lag, against the correction in use [s]

    @property
    def correction_s(self) -> float:
        return self.verdict.correction_s

    def observe(self, fix_t_s: float, bus_now_s: float) -> HostClockVerdict:
        """One fix (its receiver time) with the newest bus time seen; the verdict (its message set on a change)."""
        v = self.verdict
        if not (math.isfinite(fix_t_s) and math.isfinite(bus_now_s)):
            return v
        self.last_lag_s = bus_now_s - (fix_t_s + v.correction_s)
        self._lags.append(self.last_lag_s)
        self.n_measured += 1
        if len(self._lags) < HOST_CLOCK_MIN_FIXES:
            return self._set(v.state, math.nan, v.correction_s, "")
        lags = sorted(self._lags)
        med = lags[len(lags) // 2]
        spread = sorted(abs(x - med) for x in lags)[len(lags) // 2]
        lag_total = med + v.correction_s
        if spread > HOST_CLOCK_MAX_SPREAD_S or abs(med) <= self.tolerance_s:
            state = v.state if v.state != HostClockState.UNKNOWN else (
                HostClockState.OK if spread <= HOST_CLOCK_MAX_SPREAD_S else HostClockState.UNKNOWN)
            return self._set(state, lag_total, v.correction_s, "")
        # off by more than the tolerance, consistently
        if self.correct:
            self._lags.clear()  # judged afresh on the corrected times
            msg = (f"host clock {lag_total:+.3f} s off the receiver's UTC (bus time at a fix's arrival minus the fix's "
                   f"time): fix times moved onto the bus clock by {lag_total:+.3f} s; discipline the host clock "
                   f"(chrony/NTP, PPS) to remove this")
            return self._set(HostClockState.CORRECTED, lag_total, lag_total, msg)
        msg = (f"host clock {lag_total:+.3f} s off the receiver's UTC: outputs marked untrusted "
               f"(discipline the host clock with chrony/NTP, or let rtkdr correct it)")
        return self._set(HostClockState.OFF, lag_total, 0.0, msg if v.state != HostClockState.OFF else "")

    def _set(self, state: HostClockState, lag_s: float, correction_s: float, message: str) -> HostClockVerdict:
        if not math.isfinite(lag_s):
            lag_s = self.verdict.lag_s
        self.verdict = HostClockVerdict(state, lag_s, correction_s, message)
        return self.verdict

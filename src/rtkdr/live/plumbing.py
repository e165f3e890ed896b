"""The live loop's plumbing: the bounded input queue the sources share, and the health of the outputs.

Split out of :mod:`rtkdr.live.loop` (one concept each): :class:`InputQueue` drops the
oldest CAN frame first when full (counted); the helpers say which outputs are not
sending and which fault tags the outputs and the corrections raise.
"""

from __future__ import annotations

import threading
from collections import Counter, deque
from typing import Any

from rtkdr.live.outputs import CanOutput, OutputFix, nmea_sentences
from rtkdr.live.status import UNHEALTHY, SourceState, SourceStatus

QUEUE_POLL_S = 0.02


def _gga_only(o: OutputFix) -> bytes:
    """The GGA of an output (what a VRS caster wants: where the car is)."""
    return nmea_sentences(o).split(b"\r\n", 1)[0] + b"\r\n"


def _output_errors(can_out: CanOutput | None, extra: list[Any]) -> dict[str, str]:
    """Output name -> why it is not sending now (for the status and the CLI's one-time messages)."""
    out = {}
    if can_out is not None and not can_out.is_open:
        out["can-out"] = can_out.last_error
    for sink in extra:
        err = getattr(sink, "error", "")
        if err:
            out[sink.name] = err
    return out


def _output_faults(can_out: CanOutput | None, corrections: Any, max_age_s: float) -> list[str]:
    """Fault tags of the outputs and the corrections (``can-out-down``, ``rtcm-stale``, ...)."""
    faults = []
    if can_out is not None:
        if not can_out.is_open:
            faults.append("can-out-down")
        elif can_out.errors:
            faults.append("can-out-errors")
    if corrections is not None:
        st = corrections.state
        if st in UNHEALTHY:
            faults.append(f"rtcm-{st.value}")
        elif not corrections.age_s() <= max_age_s:
            faults.append("rtcm-stale")
    return faults


class InputQueue:
    """Bounded FIFO shared by the sources; drops the oldest CAN frame first when full (counted)."""

    def __init__(self, maxlen: int, drops: Counter, lock: threading.Lock):
        self.maxlen = maxlen
        self._q: deque = deque()
        self._cond = threading.Condition()
        self._drops = drops
        self._drops_lock = lock

    def put(self, item: tuple) -> None:
        with self._cond:
            if len(self._q) >= self.maxlen:
                self._evict()
            self._q.append(item)
            self._cond.notify_all()

    def put_wait(self, item: tuple, stop: threading.Event) -> None:
        """Wait while full instead of dropping (a file source: nothing is lost, the file just waits)."""
        with self._cond:
            while len(self._q) >= self.maxlen and not stop.is_set():
                self._cond.wait(QUEUE_POLL_S)
            self._q.append(item)
            self._cond.notify_all()

    def _evict(self) -> None:
        for i, it in enumerate(self._q):
            if it[0] == "frame":
                del self._q[i]
                reason = "queue full: oldest CAN frame dropped"
                break
        else:
            self._q.popleft()
            reason = "queue full: oldest input dropped (no CAN frame to drop)"
        with self._drops_lock:
            self._drops[reason] += 1

    def get(self, timeout: float) -> tuple | None:
        with self._cond:
            if not self._q:
                self._cond.wait(timeout)
            item = self._q.popleft() if self._q else None
            if item is not None and len(self._q) == self.maxlen - 1:
                self._cond.notify_all()  # a file source may be waiting for room
            return item

    def __len__(self) -> int:
        return len(self._q)


class _NotConfigured:
    """Stands in for a source that was not given (its status says so)."""

    def __init__(self, name: str):
        self.name = name

    def snapshot(self, *_: Any, **__: Any) -> SourceStatus:
        return SourceStatus(name=self.name, url="", state=SourceState.NOT_CONFIGURED)

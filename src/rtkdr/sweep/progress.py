"""What a running sweep has done: jobs done, failed and still to run, and an ETA from the finished ones.

The CLI's progress bar shows :meth:`SweepProgress.line`; the runner's ``on_start`` / ``on_result``
callbacks feed it (:meth:`start`, :meth:`add`). The ETA is the wall time per finished job so far times
the jobs left: with W workers busy it already includes the parallelism (jobs finish W times as often).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

from rtkdr.sweep.jobs import JobResult


@dataclass
class SweepProgress:
    """Counts of this run's jobs; ``clock`` is injectable so the ETA can be checked."""

    total: int = 0  # jobs this run will run (the journal's finished ones excluded)
    skipped: int = 0  # found finished in the journal
    done: int = 0  # finished, ok or failed
    failed: int = 0
    clock: Callable[[], float] = time.monotonic
    _t0: float = field(default=math.nan, repr=False)

    def start(self, n_pending: int, n_skipped: int) -> None:
        self.total, self.skipped, self.done, self.failed = n_pending, n_skipped, 0, 0
        self._t0 = self.clock()

    def add(self, result: JobResult) -> None:
        self.done += 1
        self.failed += not result.ok

    @property
    def eta_s(self) -> float:
        """Seconds until the last job is expected to finish (nan before the first one finished)."""
        if self.done == 0 or math.isnan(self._t0):
            return math.nan
        return (self.clock() - self._t0) / self.done * (self.total - self.done)

    def line(self) -> str:
        eta = self.eta_s
        eta_text = "ETA --" if math.isnan(eta) else f"ETA {int(eta) // 60}:{int(eta) % 60:02d}"
        skipped = f", {self.skipped} skipped (journal)" if self.skipped else ""
        return f"sweep: {self.done}/{self.total} done, {self.failed} failed{skipped}, {eta_text}"

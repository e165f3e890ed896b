"""Per-stream time checks: rate, duration, gaps, jumps, out-of-order and duplicate stamps.

Works on the times of one stream *in file order* (before any sorting), so that
what the recorder did is visible: a backward step is either a small reordering
(``out_of_order``) or a clock discontinuity (``jump``), a zero step is a
duplicate stamp, and a forward step much longer than the nominal period is a
gap (or, beyond ``jump_s``, a jump).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

GAP_FACTOR = 3.0
"""A forward step longer than GAP_FACTOR x the median period is a gap."""
JUMP_S = 300.0
"""A forward step longer than this is a clock jump, not an outage (no car log pauses 5 min mid-stream)."""
BACKWARD_JUMP_S = 1.0
"""A backward step larger than this is a clock jump; smaller ones are reordering."""


@dataclass(frozen=True)
class Gap:
    """A forward step over the gap threshold: from ``t_start_s`` to ``t_end_s`` [s]."""

    t_start_s: float
    t_end_s: float

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s


@dataclass(frozen=True)
class StreamStats:
    """What the time stamps of one stream look like (times in s, rate in Hz).

    ``rate_hz`` is 1 / median positive step (nan for fewer than 2 distinct
    times); ``duration_s`` = last - first in time order; ``gaps`` are forward
    steps over ``gap_threshold_s`` (= GAP_FACTOR x median period unless given)
    and up to ``JUMP_S``; ``n_jumps`` counts steps beyond the jump limits in
    either direction.
    """

    name: str
    n: int
    rate_hz: float
    duration_s: float
    t_first_s: float
    t_last_s: float
    gap_threshold_s: float
    gaps: tuple[Gap, ...]
    n_out_of_order: int
    n_duplicates: int
    n_jumps: int

    @property
    def n_gaps(self) -> int:
        return len(self.gaps)

    @property
    def max_gap_s(self) -> float:
        return max((g.duration_s for g in self.gaps), default=0.0)

    def summary(self) -> str:
        return (
            f"{self.name}: {self.n} records, {self.rate_hz:.2f} Hz, {self.duration_s:.1f} s, "
            f"{self.n_gaps} gaps (max {self.max_gap_s:.2f} s), {self.n_out_of_order} out of order, "
            f"{self.n_duplicates} duplicate stamps, {self.n_jumps} jumps"
        )


def check_stream(
    t_s: Iterable[float] | np.ndarray,
    name: str = "stream",
    *,
    gap_threshold_s: float | None = None,
    jump_s: float = JUMP_S,
    backward_jump_s: float = BACKWARD_JUMP_S,
) -> StreamStats:
    """Check the time stamps ``t_s`` [s] of one stream, in the order they were recorded."""
    t = np.asarray(list(t_s) if not isinstance(t_s, np.ndarray) else t_s, dtype=float)
    t = t[np.isfinite(t)]
    n = int(t.size)
    if n == 0:
        return StreamStats(name, 0, float("nan"), 0.0, float("nan"), float("nan"), float("nan"), (), 0, 0, 0)
    d = np.diff(t)
    positive = d[d > 0]
    period = float(np.median(positive)) if positive.size else float("nan")
    rate = 1.0 / period if positive.size else float("nan")
    thr = gap_threshold_s if gap_threshold_s is not None else GAP_FACTOR * period
    n_dup = int(np.count_nonzero(d == 0))
    backward = d < 0
    back_jump = backward & (-d > backward_jump_s)
    n_ooo = int(np.count_nonzero(backward & ~back_jump))
    fwd_jump = d > jump_s
    n_jumps = int(np.count_nonzero(back_jump) + np.count_nonzero(fwd_jump))
    gaps: tuple[Gap, ...] = ()
    if np.isfinite(thr):
        idx = np.nonzero((d > thr) & ~fwd_jump)[0]
        gaps = tuple(Gap(float(t[i]), float(t[i + 1])) for i in idx)
    return StreamStats(
        name=name,
        n=n,
        rate_hz=rate,
        duration_s=float(t.max() - t.min()),
        t_first_s=float(t.min()),
        t_last_s=float(t.max()),
        gap_threshold_s=float(thr),
        gaps=gaps,
        n_out_of_order=n_ooo,
        n_duplicates=n_dup,
        n_jumps=n_jumps,
    )

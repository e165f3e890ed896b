"""What a run's track rests on: the shares of fused / dr-only / init rows, and when dr-only is suspicious.

Dead reckoning while GNSS is present (the row's fault flags lack
``gnss-stale``) and the car moving (a parked car holds its position on
purpose) means the fixes were rejected: a few per cent is normal (a
validation disagreeing, a jump), a fifth of the drive points at a wrong
setting (wheel units, lever arm, latency) or a receiver the validation does
not believe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rtkdr.core.monitor import FLAG_SEPARATOR, Flag
from rtkdr.core.types import Mode
from rtkdr.io.track import Track

DR_WITH_GNSS_WARN = 0.20  # share of GNSS-present rows in dr mode above which the run warns


@dataclass(frozen=True)
class ModeShares:
    """Shares of the track's rows (0..1): fused = gnss + blend; dr_with_gnss: dr rows among the rows with GNSS
    present and the car moving."""

    n_rows: int
    fused: float
    dr_only: float
    init: float
    dr_with_gnss: float
    warning: str | None
    parked: float = 0.0  # rows at standstill (position held on purpose), whatever their mode

    def line(self) -> str:
        text = f"rows: {100 * self.fused:.1f} % fused (gnss/blend), {100 * self.dr_only:.1f} % dr-only, {100 * self.init:.1f} % init"
        return text + (f"; {100 * self.parked:.1f} % parked (position held)" if self.parked > 0.0 else "")


def mode_shares(track: Track, warn_above: float = DR_WITH_GNSS_WARN) -> ModeShares:
    n = len(track)
    if n == 0:
        return ModeShares(0, 0.0, 0.0, 0.0, 0.0, "the track is empty")
    mode = np.asarray(track.mode, dtype=object)
    fused = np.isin(mode, (Mode.GNSS, Mode.BLEND))
    dr = mode == Mode.DR
    init = mode == Mode.INIT
    faults = np.asarray(track.faults, dtype=object).tolist()
    present_for = {f: Flag.GNSS_STALE not in str(f).split(FLAG_SEPARATOR) for f in set(faults)}  # a few distinct values
    gnss_present = np.fromiter(map(present_for.__getitem__, faults), dtype=bool, count=n)
    # parked, the position is held on purpose (dr with "standstill: position held"): not fixes being rejected
    parked = np.asarray(track.standstill, dtype=bool)
    present = gnss_present & ~init & ~parked
    dr_with = float(dr[present].mean()) if present.any() else 0.0
    warning = None
    if dr_with > warn_above:
        warning = (f"dead reckoning on {100 * dr_with:.1f} % of the rows where GNSS is present (more than {100 * warn_above:.0f} %): "
                   "the fixes are being rejected; see the estimator's rejection table, the wheel-speed check and docs/faults.md")
    return ModeShares(n, float(fused.mean()), float(dr.mean()), float(init.mean()), dr_with, warning, float(parked.mean()))

"""Which unit a table's time stamps are in (s, ms, us or ns), decided from the stamps themselves.

The format says ``t_s`` is seconds, but a logger that stamps in milliseconds writes the same column
name: then every sample of a 100 Hz stream looks 10 s apart and, on a unix clock, 47,000 years after
the GNSS fixes (issue 26: "the track is empty", exit 0). The loader (:func:`rtkdr.io.drive.load_drive`)
asks :func:`time_unit` for each table's unit and the table is put in seconds once, at load
(docs/drive_format.md "Time stamps in ms or us"). The evidence, for each candidate unit:

- *clock*: the table, read in that unit, covers the same stretch of time as the GNSS table
  (their common part at least :data:`MATCH_MIN` of the longer of the two); for the GNSS table
  itself, or when there is none, that its stamps are unix seconds of this century in that unit;
- *period*: the median step between samples, in that unit, is a plausible sample period for the
  stream (:data:`PERIOD_RANGE_S`: a wheel, yaw-rate or IMU stream at 20 s is not; at 0.02 s it is).

A unit with the clock scores 2, with the period 1. Seconds are kept unless another unit scores
more than seconds and more than every other unit; then the table is converted (and said in a note).
When two non-second units tie above seconds (a relative clock whose period fits ms and us alike),
the table is refused: the stamps are not seconds and the data cannot say which they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.schema import Stream

UNITS: tuple[tuple[str, int], ...] = (("s", 1), ("ms", 1_000), ("us", 1_000_000), ("ns", 1_000_000_000))
"""Candidate units and how many of them make a second, seconds first (ties go to the earlier)."""

PERIOD_RANGE_S: dict[Stream, tuple[float, float]] = {
    Stream.GNSS: (0.01, 60.0),  # 100 Hz .. one fix a minute
    Stream.WHEELS: (1e-4, 5.0),  # CAN wheel speeds and ticks: 10 kHz .. 0.2 Hz
    Stream.YAW_RATE: (1e-4, 5.0),
    Stream.IMU: (1e-4, 5.0),
    Stream.REFERENCE: (1e-3, 60.0),
}
"""Sample periods [s] a stream may plausibly have; wide on purpose: only a unit off by 1000 falls outside."""

UNIX_RANGE_S = (946_684_800.0, 4_102_444_800.0)  # 2000-01-01 .. 2100-01-01 UTC: an absolute clock in seconds
MATCH_MIN = 0.5  # common part of two time ranges / the longer one: "the same stretch of time"
MATCH_MARGIN_S = 1.0  # slack at the ends (a stream starting a second before the first fix)
MIN_STEPS = 2  # fewer steps than this: no period evidence


@dataclass(frozen=True)
class Clock:
    """The time range [s] of the table the others are compared with (the GNSS table) and its name."""

    t_first_s: float
    t_last_s: float
    name: str


def _matches(t0: float, t1: float, clock: Clock) -> bool:
    common = min(t1, clock.t_last_s + MATCH_MARGIN_S) - max(t0, clock.t_first_s - MATCH_MARGIN_S)
    longer = max(t1 - t0, clock.t_last_s - clock.t_first_s, MATCH_MARGIN_S)
    return common >= MATCH_MIN * longer


def _median_step(t: np.ndarray) -> float:
    step = np.diff(t)
    step = step[step > 0.0]
    return float(np.median(step)) if len(step) >= MIN_STEPS else float("nan")


def time_unit(t: np.ndarray, stream: Stream, clock: Clock | None, path: Path, report: ReadReport) -> int:
    """How many of the stamps ``t`` (file order, finite) make a second: 1 when they are seconds.

    A conversion is said in a note on ``report``; stamps that are not seconds but could be two
    other units raise :class:`DriveFormatError` naming ``path``.
    """
    if len(t) == 0:
        return 1
    t0, t1 = float(np.min(t)), float(np.max(t))
    step = _median_step(t)
    low, high = PERIOD_RANGE_S[stream]
    scores, why = [], []
    for name, per_s in UNITS:
        a, b = t0 / per_s, t1 / per_s
        on_clock = _matches(a, b, clock) if clock is not None else UNIX_RANGE_S[0] <= 0.5 * (a + b) <= UNIX_RANGE_S[1]
        period_ok = step != step or low <= step / per_s <= high  # no period evidence: neutral
        scores.append(2 * on_clock + period_ok)
        why.append((on_clock, period_ok))
    best = max(scores)
    if scores[0] == best:
        return 1
    winners = [i for i, s in enumerate(scores) if s == best]
    if len(winners) > 1:
        names = " or ".join(UNITS[i][0] for i in winners)
        raise DriveFormatError(path, f"t_s is not in seconds ({_evidence(t0, t1, step, stream, clock, why, winners)}); it could be "
                                     f"{names}: write the stamps in seconds", column="t_s")
    name, per_s = UNITS[winners[0]]
    report.note(f"{path.name}: t_s is in {name}, converted to seconds ({_evidence(t0, t1, step, stream, clock, why, winners)})")
    return per_s


def _evidence(t0: float, t1: float, step: float, stream: Stream, clock: Clock | None, why, winners: list[int]) -> str:
    """The facts behind a decision, for the note or the error."""
    low, high = PERIOD_RANGE_S[stream]
    parts = []
    if step == step:
        in_units = ", ".join(f"{step / UNITS[i][1]:.3g} s in {UNITS[i][0]}" for i in winners)
        parts.append(f"the median step {step:.6g} is {in_units}; {step:.6g} s is {'a' if why[0][1] else 'no'} {stream} sample period "
                     f"({low:g}..{high:g} s)")
    fits = ", ".join(name for (name, _), (on, _) in zip(UNITS, why) if on) or "no unit"
    what = f"cover {clock.name}'s time in" if clock is not None else "are unix time in"
    parts.append(f"the stamps {t0:.15g}..{t1:.15g} {what} {fits}")
    return "; ".join(parts)

"""What the fused track and the GNSS-only baseline are called: named for the fixes the drive really has.

A track fused from a single-point receiver is not "RTK+DR", and the drive's own
single-point fixes are not "RTK only". Every table, plot and page that names the
two (``rtkdr eval``, ``rtkdr report``, ``rtkdr view``, ``rtkdr compare``, the demo)
takes its names from the two functions here, given the drive's fix types (the GGA
quality codes of gnss.csv ``fix``, docs/drive_format.md: 1 single, 2 DGNSS,
4 RTK fixed, 5 RTK float, ...).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

from rtkdr.core.types import Fix

# name of each fix class, in the order a baseline lists them (the GGA code's order)
FIX_CLASS_NAMES: dict[Fix, str] = {
    Fix.SINGLE: "single point",
    Fix.DGNSS: "DGNSS",
    Fix.PPS: "PPS",
    Fix.RTK_FIXED: "RTK fixed",
    Fix.RTK_FLOAT: "RTK float",
    Fix.DEAD_RECKONING: "receiver DR",
    Fix.MANUAL: "manual",
    Fix.SIMULATION: "simulated",
}
RTK_CLASSES = (Fix.RTK_FIXED, Fix.RTK_FLOAT)
# "RTK+DR" only when more than this share of the fixes with a position are RTK fixed/float: a real RTK
# drive has a few single/float epochs (start-up, under a bridge) and is still an RTK drive; a drive mostly
# single point with a few RTK stretches is not
RTK_SHARE_MIN = 0.5
FUSED_GNSS = "GNSS+DR"
FUSED_RTK = "RTK+DR"
BASELINE_PREFIX = "GNSS only"


def fix_counts(fix_types: Iterable[int]) -> Counter[Fix]:
    """How many fixes of each class with a position (fix 0 = no position is left out; unknown codes too)."""
    known = {int(f) for f in Fix}
    return Counter(Fix(int(f)) for f in fix_types if int(f) in known and int(f) != Fix.NONE)


def fix_classes(fix_types: Iterable[int]) -> tuple[str, ...]:
    """Names of the fix classes present, in code order: e.g. ("single point",) or ("RTK fixed", "RTK float")."""
    counts = fix_counts(fix_types)
    return tuple(name for code, name in FIX_CLASS_NAMES.items() if counts[code])


def baseline_label(fix_types: Iterable[int]) -> str:
    """The GNSS-only baseline (the drive's own fixes) named after them.

    Every class present, in code order: "GNSS only (single point)", "GNSS only
    (single point + DGNSS)", "GNSS only (single point + RTK fixed + RTK float)";
    "GNSS only" when no fix has a position.
    """
    classes = fix_classes(fix_types)
    return f"{BASELINE_PREFIX} ({' + '.join(classes)})" if classes else BASELINE_PREFIX


def fused_label(fix_types: Iterable[int]) -> str:
    """The fused track named for what it fused: "RTK+DR" when most fixes are RTK fixed/float, else "GNSS+DR"."""
    counts = fix_counts(fix_types)
    total = sum(counts.values())
    rtk = sum(counts[c] for c in RTK_CLASSES)
    return FUSED_RTK if total and rtk / total > RTK_SHARE_MIN else FUSED_GNSS

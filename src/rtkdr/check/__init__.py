"""`rtkdr check DRIVE`: a new car's sensor conventions and clocks, estimated from the data alone (docs/check.md).

:func:`check_drive` runs every check on a loaded drive and returns a :class:`CheckReport`; a later check sees
the drive with the earlier checks' high-confidence fixes applied (gyro z is compared with the corrected
yaw-rate sensor). ``report.correction().apply(drive)`` is the drive `rtkdr run` estimates on.
"""

from __future__ import annotations

from rtkdr.check.report import Check, CheckReport, Confidence, Finding, TomlLine, Verdict
from rtkdr.check.transform import Conventions

__all__ = ["Check", "CheckReport", "Confidence", "Conventions", "Finding", "TomlLine", "Verdict", "check_drive"]


def check_drive(drive) -> CheckReport:
    """Every check on ``drive`` (a :class:`rtkdr.io.drive.Drive`, as loaded: drive.toml's keys applied)."""
    from rtkdr.check import conventions as cv
    from rtkdr.check import timing
    from rtkdr.check.signals import Chords, chords, gnss_arrays

    findings: list[Finding] = [timing.clock_check(drive), timing.overlap_check(drive)]
    g = gnss_arrays(drive)
    ch = chords(g) if g is not None else Chords(*(_empty() for _ in range(6)))
    findings.append(timing.time_offset_check(drive, g, ch))
    fixed = drive

    def add(f: Finding | None) -> None:
        nonlocal fixed
        if f is None:
            return
        findings.append(f)
        if f.applies:
            fixed = f.correction.apply(fixed)

    yaw = cv.yaw_rate_check(drive, ch)
    add(yaw)
    add(cv.wheel_speed_check(drive, g))
    add(cv.imu_axes_check(fixed))
    add(cv.gyro_z_check(fixed, ch, yaw))
    findings.append(Finding(check=Check.LEVER_ARM, signal="gnss.lever_arm_x_m", verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                            summary="not observable by these checks",
                            evidence="the antenna's place along the car is not estimated here: measure it, --set gnss.lever_arm_x_m=..."))
    return CheckReport(drive=drive.name, findings=tuple(findings))


def _empty():
    import numpy as np

    return np.empty(0)

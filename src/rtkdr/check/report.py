"""The records `rtkdr check` produces: one Finding per convention, with its evidence and confidence."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Mapping

from rtkdr.check.transform import Conventions


class Confidence(StrEnum):
    HIGH = "high"
    LOW = "low"
    UNDECIDED = "undecided"


class Verdict(StrEnum):
    """What a finding says about the drive format's convention (docs/check.md)."""

    OK = "ok"  # the data agrees with the convention
    FIXABLE = "fixable"  # the convention is broken and the fix is known (drive.toml lines; `rtkdr run` applies it)
    SUSPECT = "suspect"  # looks wrong, but the fix cannot be decided from the data
    WRONG = "wrong"  # clearly wrong, and no setting fixes it (e.g. streams that never overlap)
    UNKNOWN = "not observable"  # the data cannot tell (too little motion or turning, a stream absent)
    INFO = "info"  # a measured value, not a convention (e.g. a small latency)


class Check(StrEnum):
    YAW_RATE = "yaw rate"
    WHEEL_SPEED = "wheel speed"
    IMU_AXES = "IMU axes"
    GYRO_Z = "IMU gyro z"
    TIME_OFFSET = "GNSS-bus time offset"
    OVERLAP = "time overlap"
    CLOCK = "clock"
    LEVER_ARM = "lever arm"


@dataclass(frozen=True)
class TomlLine:
    """One drive.toml setting a finding suggests: ``[section] key = value  # why``."""

    section: str
    key: str
    value: float | int | str
    why: str

    def text(self) -> str:
        v = f'"{self.value}"' if isinstance(self.value, str) else (f"{self.value:.6g}" if isinstance(self.value, float) else str(self.value))
        return f"{self.key} = {v}  # {self.why}"


@dataclass(frozen=True)
class Finding:
    """One check's result.

    signal: the file and column the finding is about; summary: what was found in a few words; evidence: the
    numbers behind it, in words; numbers: the same numbers by name (for --json); toml: the drive.toml lines
    that fix it; correction: the change `rtkdr run` applies to the loaded drive (None: nothing to apply);
    alternatives: drive.toml lines of which one, not all, is the fix when the data cannot say which (two
    sensors that disagree, the GNSS confirming neither): printed as such, never added, never applied.
    """

    check: Check
    signal: str
    verdict: Verdict
    confidence: Confidence
    summary: str
    evidence: str
    numbers: Mapping[str, float] = field(default_factory=dict)
    toml: tuple[TomlLine, ...] = ()
    correction: Conventions | None = None
    alternatives: tuple[TomlLine, ...] = ()

    @property
    def applies(self) -> bool:
        """Decided with high confidence and fixable: `rtkdr run` corrects the drive."""
        return self.verdict == Verdict.FIXABLE and self.confidence == Confidence.HIGH and self.correction is not None

    @property
    def needs_a_human(self) -> bool:
        """Looks wrong and cannot be decided or fixed from the data (`rtkdr check` exit 1)."""
        return self.verdict in (Verdict.SUSPECT, Verdict.WRONG) or (self.verdict == Verdict.FIXABLE and not self.applies)

    @property
    def blocks_run(self) -> bool:
        """A sensor convention that looks wrong but cannot be decided: `rtkdr run` stops (exit 2) unless
        --accept-conventions. Time findings are left to the run's own guards (no overlap: exit 3)."""
        return self.needs_a_human and self.check in SENSOR_CHECKS

    def line(self) -> str:
        return f"{self.check}: {self.summary} ({self.signal}; {self.evidence}; confidence {self.confidence})"

    def alternatives_text(self) -> str:
        """``one of (not both): [vehicle] yaw_rate_scale = -1 or [imu] gyro_z_scale = -1`` ("" when none)."""
        if not self.alternatives:
            return ""
        lines = " or ".join(f"[{t.section}] {t.text().split('  # ')[0]}" for t in self.alternatives)
        return f"one of (not both): {lines}"

    def as_dict(self) -> dict:
        return {"check": str(self.check), "signal": self.signal, "verdict": str(self.verdict), "confidence": str(self.confidence),
                "summary": self.summary, "evidence": self.evidence, "numbers": dict(self.numbers),
                "toml": [{"section": t.section, "key": t.key, "value": t.value, "why": t.why} for t in self.toml],
                "alternatives": [{"section": t.section, "key": t.key, "value": t.value, "why": t.why} for t in self.alternatives],
                "corrected_by_run": self.applies}


SENSOR_CHECKS = (Check.YAW_RATE, Check.WHEEL_SPEED, Check.IMU_AXES, Check.GYRO_Z)


@dataclass(frozen=True)
class CheckReport:
    drive: str
    findings: tuple[Finding, ...]

    @property
    def exit_code(self) -> int:
        """0: every convention consistent or decided; 1: something looks wrong that the data cannot settle."""
        return 1 if any(f.needs_a_human for f in self.findings) else 0

    def correction(self) -> Conventions:
        """Every high-confidence fix, composed (identity when there is none)."""
        out = Conventions()
        for f in self.findings:
            if f.applies:
                out = out.then(f.correction)
        return out

    def toml_text(self) -> str:
        """The drive.toml lines to add, grouped by section ("" when nothing is to be set)."""
        sections: dict[str, list[str]] = {}
        for f in self.findings:
            for t in f.toml:
                sections.setdefault(t.section, []).append(t.text())
        return "\n\n".join(f"[{s}]\n" + "\n".join(lines) for s, lines in sections.items())

    def as_dict(self) -> dict:
        return {"drive": self.drive, "exit_code": self.exit_code, "findings": [f.as_dict() for f in self.findings],
                "drive_toml": self.toml_text()}

"""Errors and read reports shared by every reader.

Policy: a *fatal* problem (missing required column, unparseable number in a
required field, time going backwards in a table) raises :class:`DriveFormatError`
naming the file, line and column. A *recoverable* problem (a NaN field, a
duplicate row, a bad checksum, a frame that does not decode) skips the record
and is counted in a :class:`ReadReport` with its reason. An *untidy* one the
reader can mend without guessing (a sample a little out of time order, a
decimal comma) is mended and counted as ``fixed``. Nothing is dropped or
changed without being counted.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

MAX_EXAMPLES_PER_REASON = 3


class DriveFormatError(ValueError):
    """A fatal input problem, located as precisely as the reader can."""

    def __init__(self, path: str | Path, message: str, line: int | None = None, column: str | None = None):
        self.path = str(path)
        self.line = line
        self.column = column
        where = self.path
        if line is not None:
            where += f", line {line}"
        if column is not None:
            # in drive.toml (or another TOML file) the "column" is a key
            where += f", {'key' if self.path.lower().endswith('.toml') else 'column'} '{column}'"
        super().__init__(f"{where}: {message}")


@dataclass
class ReadReport:
    """What one source gave: records per kind, rejections per reason (with examples).

    ``source`` is the file (or stream) name. ``records`` counts accepted records
    by kind (e.g. ``"gnss"``, ``"wheels"``); ``rejected`` counts skipped ones by
    reason (e.g. ``"nan field"``, ``"bad checksum"``); ``fixed`` counts records kept
    after mending, by what was done (e.g. a late sample sorted into place).
    """

    source: str
    records: Counter = field(default_factory=Counter)
    rejected: Counter = field(default_factory=Counter)
    fixed: Counter = field(default_factory=Counter)
    examples: dict[str, list[str]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def accept(self, kind: str, n: int = 1) -> None:
        self.records[kind] += n

    def reject(self, reason: str, where: str | int | None = None) -> None:
        self.rejected[reason] += 1
        self._example(reason, where)

    def fix(self, reason: str, where: str | int | None = None, n: int = 1) -> None:
        """Count ``n`` records kept after mending (``where`` an example location)."""
        self.fixed[reason] += n
        self._example(reason, where)

    def _example(self, reason: str, where: str | int | None) -> None:
        """Keep ``where`` as an example of ``reason``: each place once (three cells of one line are one "line 3")."""
        ex = self.examples.setdefault(reason, [])
        if where is not None and str(where) not in ex and len(ex) < MAX_EXAMPLES_PER_REASON:
            ex.append(str(where))

    def note(self, text: str) -> None:
        self.notes.append(text)

    @property
    def n_rejected(self) -> int:
        return sum(self.rejected.values())

    def merge(self, other: "ReadReport") -> None:
        self.records.update(other.records)
        self.rejected.update(other.rejected)
        self.fixed.update(other.fixed)
        for k, v in other.examples.items():
            for where in v:
                self._example(k, where)
        self.notes.extend(other.notes)

    def summary(self) -> str:
        acc = ", ".join(f"{k} {v}" for k, v in sorted(self.records.items())) or "nothing"
        text = f"{self.source}: read {acc}"
        if self.rejected:
            rej = "; ".join(
                f"{v} x {k}" + (f" (e.g. {', '.join(self.examples.get(k, []))})" if self.examples.get(k) else "")
                for k, v in sorted(self.rejected.items())
            )
            text += f"; skipped {rej}"
        if self.fixed:
            fix = "; ".join(
                f"{v} x {k}" + (f" (e.g. {', '.join(self.examples.get(k, []))})" if self.examples.get(k) else "")
                for k, v in sorted(self.fixed.items())
            )
            text += f"; fixed {fix}"
        return text

"""What a raw log cannot say about itself: dates, leap seconds, time systems, the CAN map."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rtkdr.io.errors import DriveFormatError
from rtkdr.io.readers.canmap import CanMap, parse_can_map

TIME_SYSTEMS = ("GPST", "UTC")


@dataclass(frozen=True)
class ReaderContext:
    """Side information for the readers (everything optional).

    date
        UTC date of the first NMEA epoch when the log has no RMC/ZDA (later
        epochs roll over midnight on their own).
    leap_seconds
        GPS-UTC [s] to use instead of the built-in table (data recorded after
        a leap second the table does not know yet).
    pos_time_system
        ``"GPST"`` or ``"UTC"`` for RTKLIB .pos files whose header does not say;
        if the header says otherwise the file is inconsistent (fatal).
    can_map
        The drive.toml ``[can]`` map with the DBC path, needed for CAN logs.
    """

    date: dt.date | None = None
    leap_seconds: int | None = None
    pos_time_system: str | None = None
    can_map: CanMap | None = None

    def __post_init__(self) -> None:
        if self.pos_time_system is not None and self.pos_time_system not in TIME_SYSTEMS:
            raise ValueError(f"pos_time_system must be one of {TIME_SYSTEMS}, not {self.pos_time_system!r}")

    @classmethod
    def from_drive_toml(
        cls, drive_toml: dict[str, Any], folder: Path, *, date: dt.date | None = None,
        source: str | Path = "drive.toml",
    ) -> "ReaderContext":
        """Build the context from a parsed drive.toml (``[gnss]`` and ``[can]`` tables).

        Recognised: ``[gnss] date`` (TOML date or "YYYY-MM-DD"), ``[gnss] leap_seconds``,
        ``[gnss] pos_time_system``; ``[can]`` as in docs/drive_format.md. ``date`` overrides
        the drive.toml date.
        """
        gnss = drive_toml.get("gnss", {}) or {}
        toml_date = gnss.get("date")
        if date is None and toml_date is not None:
            if isinstance(toml_date, dt.datetime):
                date = toml_date.date()
            elif isinstance(toml_date, dt.date):
                date = toml_date
            else:
                try:
                    date = dt.date.fromisoformat(str(toml_date))
                except ValueError as exc:
                    raise DriveFormatError(source, f"[gnss] date {toml_date!r} is not YYYY-MM-DD", column="date") from exc
        leap = gnss.get("leap_seconds")
        if leap is not None and not isinstance(leap, int):
            raise DriveFormatError(source, f"[gnss] leap_seconds must be an integer, not {leap!r}", column="leap_seconds")
        pts = gnss.get("pos_time_system")
        if isinstance(pts, str):
            pts = pts.strip().upper()  # "gpst" is GPST (the names are case-blind everywhere else too)
        if pts is not None and pts not in TIME_SYSTEMS:
            raise DriveFormatError(source, f"[gnss] pos_time_system must be one of {TIME_SYSTEMS}, not {gnss.get('pos_time_system')!r}",
                                   column="pos_time_system")
        can_table = drive_toml.get("can")
        can_map = parse_can_map(can_table, folder, source=source) if can_table else None
        return cls(date=date, leap_seconds=leap, pos_time_system=pts, can_map=can_map)

"""Read every raw device log of a drive folder into time-sorted streams.

For folders without CSV tables (or beside them): NMEA (``*.nmea``, NMEA
``*.log``/``*.txt``), UBX (``*.ubx``), RTKLIB (``*.pos``), CAN logs
(``*.log``/``*.asc``/``*.blf``/``*.trc`` through the drive.toml ``[can]`` map)
and ROS bags (``*.bag``, ``*.db3``, ``*.mcap``, ROS 2 bag folders). The folder
and its sub-folders one level down (e.g. ``raw/``) are searched.

Each stream is sorted by time (stable; the records that had to be moved are
counted as out of order) and exact duplicate records are removed (counted).
The counts, with per-file reports, are in :class:`RawStreams`.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rtkdr.core.types import GnssFix, Imu, WheelSpeed, WheelSpeeds, WheelTicks, YawRate
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.readers.context import ReaderContext
from rtkdr.io.readers.registry import SNIFF_BYTES, open_reader, sniff_kind
from rtkdr.io.readers.streamcheck import StreamStats, check_stream

GNSS_SUFFIXES = (".nmea", ".nma", ".ubx", ".pos")
CAN_SUFFIXES = (".asc", ".blf", ".trc")
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
SNIFFED_SUFFIXES = (".log", ".txt", ".gps")
"""Ambiguous suffixes: read only if the content is a log we know (a .txt may be anything)."""
CAN_KINDS = ("candump", "asc", "blf", "trc")
ROS2_BAG_MARKER = "metadata.yaml"
SEARCH_DEPTH = 1

WheelRecord = WheelSpeed | WheelSpeeds | WheelTicks


@dataclass(frozen=True)
class RawStreams:
    """Time-sorted, de-duplicated streams from a folder's raw logs (UTC unix t_s, SI).

    ``reports``: one per file read plus a final ``"streams"`` report counting
    the out-of-order records sorted and the duplicates removed per stream.
    ``sources``: the files read. ``stats``: per-stream time checks in the order
    the files gave the records (before sorting).
    """

    gnss: list[GnssFix]
    wheels: list[WheelRecord]
    yaw_rate: list[YawRate]
    imu: list[Imu]
    reports: list[ReadReport]
    sources: list[str]
    stats: dict[str, StreamStats] = field(default_factory=dict)
    n_out_of_order: dict[str, int] = field(default_factory=dict)
    n_duplicates: dict[str, int] = field(default_factory=dict)

    @property
    def empty(self) -> bool:
        return not (self.gnss or self.wheels or self.yaw_rate or self.imu)


def find_raw_logs(folder: Path, drive_toml: dict[str, Any]) -> list[tuple[Path, str | None]]:
    """(path, kind or None to sniff) of every raw log in ``folder`` (and one level of sub-folders)."""
    can_table = drive_toml.get("can") or {}
    can_log = folder / can_table["log"] if isinstance(can_table.get("log"), str) else None
    found: list[tuple[Path, str | None]] = []
    dirs = [folder] + sorted(p for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []
    for d in dirs:
        if d != folder and (d / ROS2_BAG_MARKER).is_file():
            found.append((d, "rosbag"))
            continue
        for p in sorted(d.iterdir()):
            if not p.is_file():
                continue
            s = p.suffix.lower()
            if s in GNSS_SUFFIXES or s in CAN_SUFFIXES or s in BAG_SUFFIXES or s in SNIFFED_SUFFIXES:
                found.append((p, None))
    if can_log is not None and not any(p == can_log for p, _ in found):
        raise DriveFormatError(can_log, "drive.toml [can] log names a file that does not exist")
    return found


def _kind_of(path: Path) -> str | None:
    """The reader kind for a file, None if an ambiguous-suffix file is not a log we know."""
    s = path.suffix.lower()
    if s not in SNIFFED_SUFFIXES:
        return None  # suffix decides (open_reader)
    with open(path, "rb") as f:
        head = f.read(SNIFF_BYTES)
    try:
        return sniff_kind(head, str(path))
    except DriveFormatError:
        return "unknown"


def _nan_safe_key(rec: tuple[Any, ...]) -> tuple[Any, ...]:
    # nan != nan, so two identical records with nan fields would not compare equal.
    return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in rec)


def _sort_dedup(records: list[Any], name: str, summary: ReadReport) -> tuple[list[Any], int, int]:
    n_ooo = 0
    last = -math.inf
    for r in records:
        if r.t_s < last:
            n_ooo += 1
        else:
            last = r.t_s
    if n_ooo:
        records = sorted(records, key=lambda r: r.t_s)
        summary.note(f"{name}: {n_ooo} out-of-order records sorted into time order")
    out: list[Any] = []
    seen_at_t: set[tuple[Any, ...]] = set()
    t_run = math.nan
    n_dup = 0
    for r in records:
        if r.t_s != t_run:
            t_run = r.t_s
            seen_at_t = set()
        k = _nan_safe_key(r)
        if k in seen_at_t:
            n_dup += 1
            summary.reject(f"{name}: exact duplicate record (removed)", f"t_s {r.t_s:.6f}")
            continue
        seen_at_t.add(k)
        out.append(r)
    summary.accept(name, len(out))
    return out, n_ooo, n_dup


def _nmea_if_no_nav(path: Path, rel: str, records: list, report: ReadReport, context: ReaderContext) -> tuple[list, ReadReport]:
    """A u-blox log's UBX side wins over its NMEA only when it has NAV fixes (docs/readers.md); without one (CFG/ACK
    frames only) the NMEA sentences in it are the fixes, not something to skip."""
    from rtkdr.io.readers.ubx import NMEA_IN_UBX

    n_nmea = report.rejected.get(NMEA_IN_UBX, 0)
    if not n_nmea or any(isinstance(r, GnssFix) for r in records):
        return records, report
    nmea = ReadReport(rel)
    records = list(open_reader(path, kind="nmea", report=nmea, context=context))
    nmea.note(f"{rel}: no UBX NAV fix in it: its {n_nmea} NMEA sentences read instead")
    return records, nmea


def load_raw_streams(folder: Path, drive_toml: dict[str, Any], *, date: dt.date | None = None) -> RawStreams:
    """Read all raw logs of a drive folder (see module docstring); fatal problems raise DriveFormatError."""
    folder = Path(folder)
    context = ReaderContext.from_drive_toml(drive_toml, folder, date=date, source=folder / "drive.toml")
    can_map = context.can_map
    streams: dict[str, list[Any]] = {"gnss": [], "wheels": [], "yaw_rate": [], "imu": []}
    reports: list[ReadReport] = []
    sources: list[str] = []
    for path, kind in find_raw_logs(folder, drive_toml):
        if kind is None:
            kind = _kind_of(path)
        rel = str(path.relative_to(folder))
        report = ReadReport(rel)
        if kind == "unknown":
            continue  # a .log/.txt that is no log format we read (e.g. a text note)
        is_can = kind in CAN_KINDS or path.suffix.lower() in CAN_SUFFIXES
        if is_can and can_map is None:
            report.note(f"{rel}: CAN log skipped: drive.toml has no [can] map")
            reports.append(report)
            continue
        if is_can and can_map is not None and can_map.log is not None and path != can_map.log:
            report.note(f"{rel}: CAN log skipped: drive.toml [can] log names {can_map.log.name}")
            reports.append(report)
            continue
        records = list(open_reader(path, kind=kind, report=report, context=context))
        if kind == "ubx" or (kind is None and path.suffix.lower() == ".ubx"):
            records, report = _nmea_if_no_nav(path, rel, records, report, context)
        for rec in records:
            if isinstance(rec, GnssFix):
                streams["gnss"].append(rec)
            elif isinstance(rec, (WheelSpeed, WheelSpeeds, WheelTicks)):
                streams["wheels"].append(rec)
            elif isinstance(rec, YawRate):
                streams["yaw_rate"].append(rec)
            elif isinstance(rec, Imu):
                streams["imu"].append(rec)
            else:  # a reader yielding something else is a programming error, not bad data
                raise TypeError(f"{rel}: reader yielded {type(rec).__name__}")
        reports.append(report)
        sources.append(rel)
    summary = ReadReport("streams")
    stats: dict[str, StreamStats] = {}
    ooo: dict[str, int] = {}
    dups: dict[str, int] = {}
    out: dict[str, list[Any]] = {}
    for name, recs in streams.items():
        if not recs:
            out[name] = []
            continue
        stats[name] = check_stream([r.t_s for r in recs], name)
        out[name], ooo[name], dups[name] = _sort_dedup(recs, name, summary)
    reports.append(summary)
    return RawStreams(
        gnss=out["gnss"], wheels=out["wheels"], yaw_rate=out["yaw_rate"], imu=out["imu"],
        reports=reports, sources=sources, stats=stats, n_out_of_order=ooo, n_duplicates=dups,
    )

"""What is in a drive folder: per-stream counts, rates, time checks, GNSS quality, rejections.

``inventory(folder)`` reads the folder exactly as a run does (:func:`load_drive`:
CSV tables first, raw logs for the streams without a table) and describes
the result in a :class:`DriveInventory`: which files each stream came from,
how many records, at what rate, over which UTC interval, with which gaps,
the GNSS fix-quality histogram, the wheel form, every rejected record
counted by reason, and notes on what a run will assume.

Time checks (:func:`rtkdr.io.readers.streamcheck.check_stream`) are made on
the stream as the estimator gets it. For streams taken from raw logs the
out-of-order / duplicate / jump counts are those of the *recorded* order
(before :mod:`rtkdr.io.rawlogs` sorted and de-duplicated them), since after
sorting they would always read zero. A table's reader sorts a slightly late
sample into place and drops a repeated stamp (a bigger step back is fatal),
so its out-of-order and duplicate counts are the reader's (what it sorted and
dropped, the same numbers as its read note) plus what the stream still shows.
"""

from __future__ import annotations

import datetime as dt
import math
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rtkdr.core.types import Fix, WheelSpeed, WheelSpeeds, WheelTicks
from rtkdr.io.drive import TABLE_STEMS, Drive, load_drive, source_notes, table_file
from rtkdr.io.errors import ReadReport
from rtkdr.io.parquet_tables import PARQUET_SUFFIX
from rtkdr.io.readers.streamcheck import StreamStats, check_stream

STREAMS: tuple[str, ...] = ("gnss", "wheels", "yaw_rate", "imu", "reference")
CSV_TABLE = {name: f"{name}.csv" for name in STREAMS}
TABLE_FILES = frozenset(f"{name}{suffix}" for name in TABLE_STEMS for suffix in (".csv", PARQUET_SUFFIX))
RAW_STREAMS: tuple[str, ...] = ("gnss", "wheels", "yaw_rate", "imu")  # reference is never taken from raw logs
RAW_SUMMARY_SOURCE = "streams"  # the rawlogs report that sums up sorting/de-duplication, not a file
WHEEL_FORM_OF: dict[type, str] = {WheelSpeed: "speed", WheelSpeeds: "four", WheelTicks: "ticks"}


@dataclass(frozen=True)
class StreamInventory:
    """One stream: where it came from, how many records, its time checks (s, Hz)."""

    name: str
    sources: tuple[str, ...]
    n: int
    rate_hz: float  # 1 / median positive step; nan with fewer than 2 distinct times
    duration_s: float
    t_first_s: float
    t_last_s: float
    gap_threshold_s: float
    n_gaps: int
    max_gap_s: float
    n_out_of_order: int
    n_duplicates: int
    n_jumps: int
    recorded_order: bool  # True: order counts are of the raw logs as recorded (before sorting)

    @property
    def start_utc(self) -> str:
        return utc_iso(self.t_first_s)

    @property
    def end_utc(self) -> str:
        return utc_iso(self.t_last_s)


@dataclass(frozen=True)
class FixCount:
    """One row of the fix-quality histogram: NMEA GGA quality code, its name, count, share of epochs."""

    code: int
    name: str
    count: int
    share: float


@dataclass(frozen=True)
class GnssQuality:
    fixes: tuple[FixCount, ...]
    h_std_median_m: float  # median of the receiver's own 1-sigma horizontal std; nan if it gives none
    n_h_std: int  # epochs with a finite h_std_m

    def histogram(self) -> dict[int, int]:
        return {f.code: f.count for f in self.fixes}


@dataclass(frozen=True)
class WheelInventory:
    """The wheel form(s) (speed / four / ticks, most frequent first) and the share of records in reverse."""

    forms: tuple[tuple[str, int], ...]
    n_reverse: int
    reverse_share: float

    @property
    def form(self) -> str:
        return self.forms[0][0]


@dataclass(frozen=True)
class Rejection:
    """Records one source skipped for one reason, with up to three examples (line/byte/frame)."""

    source: str
    reason: str
    count: int
    examples: tuple[str, ...]


@dataclass(frozen=True)
class SourceRead:
    """What one file (or the raw-stream summary) gave: accepted records by kind, rejected in total."""

    source: str
    records: tuple[tuple[str, int], ...]
    n_rejected: int
    notes: tuple[str, ...]


@dataclass(frozen=True)
class DriveInventory:
    name: str
    folder: str
    description: str
    streams: tuple[StreamInventory, ...]  # only the streams that have records, in STREAMS order
    gnss_quality: GnssQuality | None
    wheels: WheelInventory | None
    segments: tuple[tuple[str, int, float], ...]  # (label, count, total duration [s])
    reads: tuple[SourceRead, ...]
    rejections: tuple[Rejection, ...]
    notes: tuple[str, ...]

    def stream(self, name: str) -> StreamInventory | None:
        return next((s for s in self.streams if s.name == name), None)

    @property
    def n_rejected(self) -> int:
        return sum(r.count for r in self.rejections)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (nan -> None, UTC times added)."""
        d = _json_safe(asdict(self))
        for s, obj in zip(d["streams"], self.streams):
            s["start_utc"] = obj.start_utc
            s["end_utc"] = obj.end_utc
        if self.gnss_quality is not None:
            d["gnss_quality"]["histogram"] = {str(k): v for k, v in self.gnss_quality.histogram().items()}
        if self.wheels is not None:
            d["wheels"]["form"] = self.wheels.form
            d["wheels"]["forms"] = dict(self.wheels.forms)
        d["reads"] = [{**r, "records": dict(r["records"])} for r in d["reads"]]
        d["segments"] = [{"label": lab, "count": n, "duration_s": dur} for lab, n, dur in d["segments"]]
        return d


def utc_iso(t_s: float) -> str:
    """Unix seconds -> ISO 8601 UTC with milliseconds ('' for nan)."""
    if not math.isfinite(t_s):
        return ""
    return dt.datetime.fromtimestamp(t_s, tz=dt.timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def fix_name(code: int) -> str:
    try:
        return Fix(code).name.lower().replace("_", " ")
    except ValueError:
        return f"unknown ({code})"


def inventory(folder: str | Path) -> DriveInventory:
    """Read the drive folder as a run would and describe it (fatal read problems raise DriveFormatError)."""
    folder = Path(folder)
    drive = load_drive(folder)
    raw_named = [n for n in RAW_STREAMS if table_file(folder, CSV_TABLE[n]) is None and getattr(drive, n)]
    recorded: dict[str, StreamStats] = {}
    if raw_named:
        # load_drive keeps the raw streams sorted and de-duplicated only; the recorded-order checks
        # need the raw logs once more (cost: one more read of the logs, only for raw-sourced streams)
        from rtkdr.io.rawlogs import load_raw_streams

        recorded = load_raw_streams(folder, drive.config).stats
    return inventory_of(drive, recorded)


def inventory_of(drive: Drive, recorded: dict[str, StreamStats] | None = None) -> DriveInventory:
    """Describe a loaded drive; ``recorded``: raw-log stream stats in recorded order (RawStreams.stats)."""
    recorded = recorded or {}
    folder = Path(drive.folder)
    streams: list[StreamInventory] = []
    for name in STREAMS:
        t = _times(drive, name)
        if t.size == 0:
            continue
        table = table_file(folder, CSV_TABLE[name])
        from_csv = name == "reference" or table is not None
        sources = (table.name if table is not None else CSV_TABLE[name],) if from_csv else _raw_sources(drive.reports, name)
        mended = _table_mended(drive.reports, table.name) if table is not None else (0, 0)
        streams.append(_stream_inventory(name, sources, t, None if from_csv else recorded.get(name), mended))
    return DriveInventory(
        name=drive.name,
        folder=str(folder),
        description=str(drive.config.get("description", "")),
        streams=tuple(streams),
        gnss_quality=_gnss_quality(drive),
        wheels=_wheel_inventory(drive),
        segments=_segments(drive),
        reads=tuple(_source_read(r) for r in drive.reports),
        rejections=tuple(
            Rejection(r.source, reason, n, tuple(r.examples.get(reason, ())))
            for r in drive.reports for reason, n in sorted(r.rejected.items(), key=lambda kv: -kv[1])
        ),
        notes=tuple(_notes(drive, folder)),
    )


def _times(drive: Drive, name: str) -> np.ndarray:
    if name == "reference":
        return np.asarray(drive.reference.t_s, dtype=float) if drive.reference is not None else np.zeros(0)
    return np.fromiter((r.t_s for r in getattr(drive, name)), dtype=float)


def _raw_sources(reports: list[ReadReport], name: str) -> tuple[str, ...]:
    return tuple(r.source for r in reports if r.source != RAW_SUMMARY_SOURCE and r.records.get(name, 0) > 0)


def _table_mended(reports: list[ReadReport], table_name: str) -> tuple[int, int]:
    """(samples sorted into place, repeated stamps dropped) by the reader of the table ``table_name``
    (rtkdr.io.table_time: its ReadReport reasons)."""
    late = f"{table_name}: sample out of time order, sorted into place"
    repeated = f"{table_name}: repeated time stamp"
    return (sum(r.fixed.get(late, 0) for r in reports), sum(r.rejected.get(repeated, 0) for r in reports))


def _stream_inventory(name: str, sources: tuple[str, ...], t: np.ndarray, recorded: StreamStats | None,
                      mended: tuple[int, int] = (0, 0)) -> StreamInventory:
    s = check_stream(t, name)  # what the estimator gets: rate, duration, gaps
    order = recorded if recorded is not None else s
    return StreamInventory(
        name=name, sources=sources, n=s.n, rate_hz=s.rate_hz, duration_s=s.duration_s,
        t_first_s=s.t_first_s, t_last_s=s.t_last_s, gap_threshold_s=s.gap_threshold_s,
        n_gaps=s.n_gaps, max_gap_s=s.max_gap_s,
        n_out_of_order=order.n_out_of_order + mended[0], n_duplicates=order.n_duplicates + mended[1], n_jumps=order.n_jumps,
        recorded_order=recorded is not None,
    )


def _gnss_quality(drive: Drive) -> GnssQuality | None:
    if not drive.gnss:
        return None
    counts = Counter(int(g.fix) for g in drive.gnss)
    n = len(drive.gnss)
    h = np.array([g.h_std_m for g in drive.gnss], dtype=float)
    h = h[np.isfinite(h)]
    return GnssQuality(
        fixes=tuple(FixCount(code, fix_name(code), c, c / n) for code, c in sorted(counts.items())),
        h_std_median_m=float(np.median(h)) if h.size else math.nan,
        n_h_std=int(h.size),
    )


def _is_reverse(r: WheelSpeed | WheelSpeeds | WheelTicks) -> bool:
    if r.reverse:
        return True
    # signed speeds also mean reverse (core.types.WheelSpeed); ticks carry no sign of their own
    if isinstance(r, WheelSpeed):
        return r.speed_mps < 0
    if isinstance(r, WheelSpeeds):
        return (r.fl_mps + r.fr_mps + r.rl_mps + r.rr_mps) < 0
    return False


def _wheel_inventory(drive: Drive) -> WheelInventory | None:
    if not drive.wheels:
        return None
    forms = Counter(WHEEL_FORM_OF[type(r)] for r in drive.wheels)
    n_rev = sum(1 for r in drive.wheels if _is_reverse(r))
    return WheelInventory(tuple(forms.most_common()), n_rev, n_rev / len(drive.wheels))


def _segments(drive: Drive) -> tuple[tuple[str, int, float], ...]:
    acc: dict[str, list[float]] = {}
    for s in drive.segments:
        acc.setdefault(s.label, []).append(s.t_end_s - s.t_start_s)
    return tuple((label, len(d), float(sum(d))) for label, d in acc.items())


def _source_read(r: ReadReport) -> SourceRead:
    return SourceRead(r.source, tuple(sorted(r.records.items())), r.n_rejected, tuple(r.notes))


def _notes(drive: Drive, folder: Path) -> list[str]:
    """What a run of this drive will assume or cannot do (wording as the run's own notes where they exist)."""
    notes: list[str] = []
    from rtkdr.io.missing import missing_stream_message

    for stream in ("gnss", "wheels"):
        if not getattr(drive, stream):
            notes.append(missing_stream_message(drive, stream).removeprefix(f"{drive.folder}: ") + ": `rtkdr run` cannot run this drive")
    notes.extend(source_notes(drive))
    if drive.gnss and not any(math.isfinite(g.h_std_m) for g in drive.gnss):
        notes.append("GNSS gives no h_std_m: the per-fix default std of the parameters (gnss.std_*_m) is used")
    if drive.wheels:
        forms = {WHEEL_FORM_OF[type(r)] for r in drive.wheels}
        if len(forms) > 1:
            notes.append(f"wheel records in more than one form ({', '.join(sorted(forms))}): the estimator takes each as it comes")
        if "ticks" in forms:
            missing = [k for k in ("ticks_per_rev", "wheel_circumference_m") if k not in drive.config.get("vehicle", {})]
            if missing:
                notes.append(f"wheel ticks but drive.toml [vehicle] lacks {', '.join(missing)}: the parameter defaults are used")
    if drive.reference is None:
        notes.append("no reference.csv: a run can be made, but not evaluated")
    # raw logs read (load_drive reads them all once any stream lacks a table) whose records were not used
    for r in drive.reports:
        if r.source == RAW_SUMMARY_SOURCE or r.source in TABLE_FILES:
            continue
        unused = [k for k in RAW_STREAMS if r.records.get(k, 0) > 0 and table_file(folder, CSV_TABLE[k]) is not None]
        if unused:
            notes.append(f"{r.source}: its {', '.join(unused)} records are not used ({', '.join(CSV_TABLE[k] for k in unused)} present)")
    return notes


def _json_safe(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    return v

"""``--record DIR``: the live session as a drive folder that ``rtkdr run DIR`` replays bit for bit.

Crash-safe: written as the session runs, so what is on disk is a drive
folder at any moment (a SIGTERM, a kill -9 or a power cut loses at most the
last ``FLUSH_EVERY_S``):

* ``drive.toml``, ``params.toml`` and ``README.md`` are written at start;
  ``drive.toml`` is rewritten (atomically, by rename) when the plane is known;
* table rows are collected in memory and written as whole lines with one
  ``write`` per table, then ``fsync``-ed, every ``FLUSH_EVERY_S`` by the
  recorder's own flusher thread (an fsync can take milliseconds: never in
  the estimator thread); the rows of all tables are taken in one snapshot,
  so a step's inputs are on disk with its track row. A kill never leaves
  half a row, so the folder always replays with ``rtkdr run``.

The files:

* ``gnss.csv``, ``wheels.csv``, ``yaw_rate.csv``, ``imu.csv`` -- every input the
  estimator was given, as received (after decoding), in the order processed;
* ``track.csv`` -- every output step (the same columns as ``rtkdr run``);
* ``drive.toml`` -- name, ``[projection] crs`` = the exact plane the live
  session used (TM on ``--origin`` or the first fix), so the replay projects
  the fixes to the same grid coordinates, and the ``[vehicle]`` table of
  ``--drive-config`` (tick geometry, latencies), so the replay uses the same;
* ``params.toml`` (the session's parameters) and ``calib_start.json`` (a copy
  of the ``--calib`` file, if any); ``README.md`` gives the replay command.

Bit for bit: floats are written with ``repr`` (shortest round-trip form), and
angles that the drive format keeps in degrees (``yaw_rate_dps``, ``gyro_*_dps``,
``course_deg``) are written as the decimal whose ``x * pi/180`` -- what the
drive reader computes -- is exactly the radians the engine got (found by
stepping a few ulps round ``degrees(x)``; a value with none is counted in
``inexact_angles``). The replay then gives the same samples; it gives the
same *order* when the live loop processed the inputs in time order, which
the loop counts (``LiveStatus.events["gnss fix after a later speed step"]``:
a fix that arrived after the wheel step following its time is processed one
step later live than in a replay).
"""

from __future__ import annotations

import math
import os
import shutil
import threading
from pathlib import Path
from typing import IO, Any

from rtkdr.core.config import Params
from rtkdr.core.types import GnssFix, Imu, StepOutput, WheelSpeed, WheelSpeeds, WheelTicks, YawRate
from rtkdr.io import schema
from rtkdr.io.track import CSV_ORDER, DEFAULT_FLOAT_FORMAT, FLAG_COLUMNS, FLOAT_FORMAT, NUMERIC_COLUMNS

DEG = schema.DEG  # the drive reader's factor (rtkdr.io.drive.DEG)
ULP_SEARCH = 8
FLUSH_EVERY_S = 0.5  # wall time between flushes: a crash loses at most this much of the record

_TRACK_FACTORS = {name: (attr, f) for name, attr, f in NUMERIC_COLUMNS}
_WHEEL_RECORDS = {
    WheelSpeeds: ("wheel speeds", schema.WHEEL_SPEEDS),
    WheelTicks: ("wheel ticks", schema.WHEEL_TICKS),
    WheelSpeed: ("vehicle speed", schema.WHEEL_SPEED),
}


def _f(v: float) -> str:
    """A float as the shortest text that reads back to the same float; nan -> empty field."""
    return repr(float(v)) if math.isfinite(v) else ""


def exact_degrees(x_rad: float) -> tuple[str, bool]:
    """Decimal degrees ``d`` with ``float(d) * DEG == x_rad`` exactly (True), else the nearest (False)."""
    if not math.isfinite(x_rad):
        return "", True
    d = x_rad / DEG
    if d * DEG == x_rad:
        return repr(d), True
    lo = hi = d
    for _ in range(ULP_SEARCH):
        lo, hi = math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf)
        for c in (lo, hi):
            if c * DEG == x_rad:
                return repr(c), True
    return repr(d), False


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def params_toml(params: Params) -> str:
    lines = ["# rtkdr parameters of the live session (rtkdr run DIR --params DIR/params.toml)"]
    for section, body in params.to_dict().items():
        lines.append(f"\n[{section}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


ARRIVAL_FILE = "arrival.csv"
FLUSH_ORDER = {ARRIVAL_FILE: 1, "track.csv": 2}  # written after the input tables, in this order (Recorder.flush)
ARRIVAL_COMMENT = "# rtkdr live: one row per recorded input, in the order the estimator saw them (rtkdr run replays in it)"
ARRIVAL_STREAMS = {"gnss.csv": "gnss", "wheels.csv": "wheels", "yaw_rate.csv": "yaw_rate", "imu.csv": "imu"}


class _Table:
    """One CSV table: rows pending in memory, appended as whole lines by ``flush``."""

    def __init__(self, path: Path, header: str, comment: str):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.pending: list[str] = [comment + "\n" + header + "\n"]
        self.rows = 0

    def take(self) -> bytes:
        """The pending rows as bytes (the caller holds the recorder's lock)."""
        data = "".join(self.pending).encode("utf-8")
        self.pending = []
        return data

    def write(self, data: bytes, sync: bool) -> None:
        if data:
            view = memoryview(data)
            while view:  # one write for a regular file; the loop only guards against a short write
                view = view[os.write(self.fd, view):]
            if sync:
                os.fsync(self.fd)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class Recorder:
    """Appends inputs and outputs to a drive folder that replays at any moment (see the module docstring).

    ``vehicle``: the ``[vehicle]`` table of the session's drive.toml (copied to
    the record's drive.toml); ``crs_srs``: the plane, if known at start
    (``set_plane`` later otherwise). ``close(notes)`` flushes and finishes the README.
    """

    def __init__(self, folder: Path, params: Params, calib_file: Path | None = None, name: str | None = None,
                 vehicle: dict[str, Any] | None = None, crs_srs: str | None = None):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.name = name or self.folder.name
        self.params = params
        self.vehicle = dict(vehicle or {})
        self.crs_srs = crs_srs
        self._tables: dict[str, _Table] = {}
        self._wheel_form: str | None = None
        self.rows: dict[str, int] = {}
        self.inexact_angles = 0
        self.flushes = 0
        self._lock = threading.Lock()  # pending rows: appended by the estimator thread, taken by the flusher
        self._io_lock = threading.Lock()  # one flush at a time (flusher thread, close)
        self._stop = threading.Event()
        self.refused: dict[str, int] = {}  # inputs that cannot go in the folder's format (counted, reported)
        _write_atomic(self.folder / "params.toml", params_toml(params))
        self.calib_copy: Path | None = None
        if calib_file is not None:
            self.calib_copy = self.folder / "calib_start.json"
            shutil.copyfile(calib_file, self.calib_copy)
        self._write_drive_toml()
        self._write_readme(["Session in progress (or ended without a clean stop): the tables hold everything up to the last flush."])
        self._open("track.csv", ",".join(CSV_ORDER),
                   "# rtkdr live: fused track as output; heading_deg true compass [0, 360); h_std_m 1-sigma horizontal")
        self.flush(sync=True)
        self._flusher = threading.Thread(target=self._flush_loop, name="rtkdr-live-record-flush", daemon=False)
        self._flusher.start()

    def _flush_loop(self) -> None:
        while not self._stop.wait(FLUSH_EVERY_S):
            self.flush()

    def _write_drive_toml(self) -> None:
        lines = [f"name = {_toml_value(self.name)}", 'description = "recorded by rtkdr live"']
        if self.crs_srs:
            lines += ["", "[projection]", f"crs = {_toml_value(self.crs_srs)}  # the live session's plane"]
        if self.vehicle:
            lines += ["", "[vehicle]  # from the session's --drive-config"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in self.vehicle.items()]
        _write_atomic(self.folder / "drive.toml", "\n".join(lines) + "\n")

    def _write_readme(self, notes: list[str]) -> None:
        replay = f"rtkdr run {self.folder} --params {self.folder / 'params.toml'}"
        if self.calib_copy is not None:
            replay += f" --calib {self.calib_copy}"
        body = [f"# {self.name}", "", "Recorded by `rtkdr live`. Replay:", "", f"    {replay}", ""]
        if self.rows:
            body.append("Rows: " + ", ".join(f"{k} {v}" for k, v in sorted(self.rows.items())))
        if self.inexact_angles:
            body.append(f"Angles without an exact degree form (replay may differ in the last bit): {self.inexact_angles}")
        for k, v in sorted(self.refused.items()):
            body.append(f"Not recorded: {k}: {v}")
        body += [f"Note: {n}" for n in notes]
        _write_atomic(self.folder / "README.md", "\n".join(body) + "\n")

    def set_plane(self, crs_srs: str) -> None:
        """The session's plane is now known: drive.toml gets it (replaced atomically)."""
        if crs_srs != self.crs_srs:
            self.crs_srs = crs_srs
            self._write_drive_toml()

    def _open(self, name: str, header: str, comment: str) -> _Table:
        t = _Table(self.folder / name, header, comment)
        with self._lock:
            self._tables[name] = t
        self.rows[name] = 0
        return t

    def _write(self, name: str, header: str, comment: str, row: list[str]) -> None:
        t = self._tables.get(name) or self._open(name, header, comment)
        line = ",".join(row) + "\n"
        arrival = self._tables.get(ARRIVAL_FILE) or self._open(ARRIVAL_FILE, "stream", ARRIVAL_COMMENT)
        with self._lock:
            t.pending.append(line)
            if name in ARRIVAL_STREAMS:
                # the order the estimator saw the inputs in: a fix that came after later wheel samples is replayed
                # after them too (rtkdr run reads it), so the record replays row for row
                arrival.pending.append(ARRIVAL_STREAMS[name] + "\n")
        self.rows[name] += 1
        if name in ARRIVAL_STREAMS:
            self.rows[ARRIVAL_FILE] += 1  # the README's row count (it said 0 while the file held every row)

    def _deg(self, x: float) -> str:
        text, exact = exact_degrees(x)
        if not exact:
            self.inexact_angles += 1
        return text
    # ------------------------------------------------------------------ inputs
    def _cells(self, record: Any, columns: tuple[schema.Column, ...]) -> list[str]:
        """The record's fields as the schema's columns (by field name): exact degrees, shortest floats."""
        cells = []
        for c in columns:
            v = getattr(record, c.field)
            if c.kind == schema.Kind.BOOL:
                cells.append("1" if v else "0")
            elif c.kind == schema.Kind.INT:
                cells.append(str(int(v)) if math.isfinite(v) else "")
            elif c.si_factor == DEG:
                cells.append(self._deg(v))
            else:
                cells.append(_f(v))
        return cells

    def _write_record(self, stream: schema.Stream, columns: tuple[schema.Column, ...], comment: str, record: Any) -> None:
        self._write(f"{stream}.csv", ",".join(c.name for c in columns), comment, self._cells(record, columns))

    def gnss(self, g: GnssFix) -> None:
        self._write_record(schema.Stream.GNSS, schema.GNSS, "# rtkdr live: GNSS fixes as received (receiver UTC t_s)", g)

    def sample(self, s: Any) -> None:
        if isinstance(s, (WheelSpeeds, WheelSpeed, WheelTicks)):
            form = type(s).__name__
            if self._wheel_form is None:
                self._wheel_form = form
            elif form != self._wheel_form:
                # wheels.csv holds one form; a second kind of speed input cannot be replayed from it
                key = f"wheels.csv: {form} after {self._wheel_form} (not recorded)"
                self.refused[key] = self.refused.get(key, 0) + 1
                return
            what, columns = _WHEEL_RECORDS[type(s)]
            self._write_record(schema.Stream.WHEELS, (*columns, schema.REVERSE), f"# rtkdr live: {what} as received", s)
        elif isinstance(s, YawRate):
            self._write_record(schema.Stream.YAW_RATE, schema.YAW_RATE, "# rtkdr live: yaw rate as received (+ left)", s)
        elif isinstance(s, Imu):
            self._write_record(schema.Stream.IMU, schema.IMU, "# rtkdr live: IMU as received (vehicle frame, specific force)", s)

    # ------------------------------------------------------------------ outputs
    def step(self, out: StepOutput, lat_deg: float, lon_deg: float, heading_deg: float) -> None:
        """One track row, formatted exactly as rtkdr.io.track.write_track_csv formats it."""
        values = {"lat_deg": lat_deg, "lon_deg": lon_deg, "heading_deg": heading_deg}
        row = []
        for name in CSV_ORDER:
            if name in _TRACK_FACTORS:
                attr, factor = _TRACK_FACTORS[name]
                v = values[attr] if attr in values else float(getattr(out, attr)) * factor
                row.append(FLOAT_FORMAT.get(name, DEFAULT_FLOAT_FORMAT) % v if math.isfinite(v) else "")
            elif name in FLAG_COLUMNS:
                row.append("1" if getattr(out, name) else "0")
            else:
                row.append(str(getattr(out, name)))
        line = ",".join(row) + "\n"
        with self._lock:
            self._tables["track.csv"].pending.append(line)
        self.rows["track.csv"] += 1

    # ------------------------------------------------------------------ end
    def flush(self, sync: bool = True) -> None:
        """Append the pending rows of every table (whole lines, one snapshot of all tables), fsync if ``sync``.

        The inputs go to disk first, then their arrival order, the fused track last: a crash (kill -9) between two
        writes never leaves a track row whose inputs are missing, so the record always replays every live row.
        """
        with self._io_lock:
            with self._lock:
                chunks = [(t, t.take()) for t in self._tables.values()]
            chunks.sort(key=lambda c: FLUSH_ORDER.get(c[0].path.name, 0))  # stable: the inputs keep their order
            for t, data in chunks:
                t.write(data, sync)
            self.flushes += 1

    def close(self, notes: list[str]) -> None:
        """Stop the flusher, flush and close the tables; finish the README (rows, notes)."""
        self._stop.set()
        if self._flusher.is_alive():
            self._flusher.join()
        self.flush()
        for t in self._tables.values():
            os.close(t.fd)
        self._tables = {}
        self._write_readme(notes)

"""The replay loop: a thin layer over :class:`rtkdr.core.Engine`.

Streams are projected to the drive's plane, merged by time (each stream is
already time-ordered) and pushed one by one; every speed-sensor step gives one
row of the track. Nothing here changes the estimator's behaviour.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field
from itertools import chain
from operator import attrgetter, itemgetter
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from rtkdr.compiled import new_engine, select_engine
from rtkdr.core import Calibration, Params
from rtkdr.core.types import STEP_FIELDS, GnssPosition, StepOutput, YawRate
from rtkdr.io import schema
from rtkdr.io.drive import Drive, gyro_z_as_yaw_rate, source_notes
from rtkdr.io.errors import ReadReport
from rtkdr.io.projection import Plane, fix_latlon
from rtkdr.io.tables import paused_gc
from rtkdr.io.track import Track

PROGRESS_EVERY = 20000  # samples between progress callbacks


class RunError(ValueError):
    """The drive cannot be run (e.g. no GNSS or no speed source)."""


@dataclass(frozen=True)
class RunResult:
    """A fused track with everything needed to understand and evaluate it."""

    drive_name: str
    track: Track
    plane: Plane
    params: Params
    calibration_start: Calibration
    calibration_end: Calibration
    engine_rejections: dict[str, int]
    read_reports: list[ReadReport]
    notes: list[str] = field(default_factory=list)
    n_samples: int = 0
    wall_s: float = 0.0
    # the Kalman fusion's 1-sigma of the end calibration (yaw-rate offset [rad/s], wheel scale [1]); nan: unknown
    calibration_end_std: tuple[float, float] = (math.nan, math.nan)


def params_for_drive(drive: Drive, base: Params | None = None, overrides: dict[str, Any] | None = None) -> Params:
    """Defaults, then what the drive folder says (drive.toml), then the user's file, then ``--set``."""
    params = Params()
    implied = dict(drive.vehicle_overrides())
    crs = drive.config.get("projection", {}).get("crs")
    if crs:
        implied["projection.crs"] = str(crs)
    params = params.with_overrides(implied, source=f"{drive.folder}/drive.toml")
    if base is not None:
        # the user's parameter file wins over the folder for every key it sets differently from the defaults
        default_rows = {k: v for k, v, _, _ in Params().rows()}
        user = {k: v for k, v, _, _ in base.rows() if default_rows[k] != v}
        params = params.with_overrides(user, source="parameters")
    if overrides:
        params = params.with_overrides(overrides)
    return params


def gnss_positions(drive: Drive, plane: Plane) -> list[GnssPosition]:
    """The drive's fixes in the plane."""
    if not drive.gnss:
        return []
    east, north = plane.fixes_to_grid(drive.gnss)
    return [
        GnssPosition(t_s=g.t_s, east_m=e, north_m=n, up_m=g.height_m, fix=g.fix, h_std_m=g.h_std_m)
        for g, e, n in zip(drive.gnss, east.tolist(), north.tolist())
    ]


def course_grid_yaw(drive: Drive, plane: Plane) -> np.ndarray:
    """The fixes' course over ground as grid yaw [rad] (nan where the receiver gives none), same order as drive.gnss."""
    course = np.array([g.course_rad for g in drive.gnss], dtype=float)
    return plane.grid_yaw_rad(np.degrees(course), *fix_latlon(drive.gnss)) if len(course) else course


def plane_for(drive: Drive, params: Params) -> Plane:
    return Plane.for_drive(params.projection.crs, *fix_latlon(drive.gnss))


def merged_samples(drive: Drive, plane: Plane, notes: list[str]) -> Iterable:
    """All input samples in time order; yaw rate from the IMU's gyro_z when there is no yaw-rate sensor."""
    yaw = drive.yaw_rate
    if gyro_z_as_yaw_rate(drive):
        yaw = [YawRate(t_s=s.t_s, yaw_rate_rps=s.gyro_z_rps) for s in drive.imu if math.isfinite(s.gyro_z_rps)]
    notes.extend(source_notes(drive))
    gnss = gnss_positions(drive, plane)
    order = arrival_order(drive, notes) if yaw is drive.yaw_rate else None
    if order is not None:
        return _in_arrival_order(order, {"gnss": gnss, "wheels": drive.wheels, "yaw_rate": yaw, "imu": drive.imu})
    streams = [s for s in (yaw, drive.imu, drive.wheels, gnss) if s]
    return time_merge(streams)


def time_merge(streams: list[list]) -> list:
    """The samples of time-ordered streams in one time order; ties keep the stream order given.

    Vectorised: a stable argsort of the concatenated times is exactly ``heapq.merge`` (which breaks
    ties by the iterable's position) when every stream is non-decreasing; a stream that is not
    (a raw log, an injected fault) goes through ``heapq.merge`` itself so the order stays the same.
    """
    times = [np.fromiter(map(itemgetter(0), s), dtype=float, count=len(s)) for s in streams]
    if any((np.diff(t) < 0.0).any() or np.isnan(t).any() for t in times):
        return list(heapq.merge(*streams, key=attrgetter("t_s")))
    if len(streams) == 1:
        return list(streams[0])
    order = np.argsort(np.concatenate(times), kind="stable").tolist()
    pool = [x for s in streams for x in s]
    return [pool[i] for i in order]


ARRIVAL_FILE = "arrival.csv"  # written by rtkdr live's recorder (docs/drive_format.md)


def arrival_order(drive: Drive, notes: list[str]) -> list[str] | None:
    """The stream of each input in the order a live session's estimator saw them (arrival.csv), or None.

    Used only when every table was read without a skipped row: a skipped row would shift the order.
    """
    path = Path(drive.folder) / ARRIVAL_FILE
    if not path.is_file():
        return None
    if any(sum(r.rejected.values()) for r in drive.reports):
        notes.append(f"{path.name} ignored: a table had skipped rows, so the recorded order cannot be followed (time order used)")
        return None
    lines = [ln.strip() for ln in path.read_text(encoding="utf-8", errors="replace").splitlines() if ln.strip() and not ln.startswith("#")]
    order = lines[1:] if lines and lines[0] == "stream" else lines
    notes.append(f"inputs replayed in the order the live estimator saw them ({path.name}, {len(order)} rows)")
    return order


def _in_arrival_order(order: list[str], streams: dict[str, list]) -> Iterable:
    """Samples in the recorded order; what the order does not reach (a record cut mid-flush) follows by time."""
    its = {name: iter(v) for name, v in streams.items()}
    for name in order:
        it = its.get(name)
        sample = next(it, None) if it is not None else None
        if sample is not None:
            yield sample
    yield from heapq.merge(*(list(it) for it in its.values()), key=attrgetter("t_s"))


def _require_gtsam(what: str) -> None:
    """The factor graphs need the optional GTSAM package: a user error naming the extra, not an ImportError."""
    try:
        import gtsam  # noqa: F401
    except ImportError as e:
        raise RunError(f"{what} needs GTSAM, an optional dependency: pip install 'rtkdr[graph]' ({e})") from None


def run_drive(
    drive: Drive,
    params: Params | None = None,
    calibration: Calibration | None = None,
    progress: Callable[[float], None] | None = None,
    on_sample: Callable[[object, StepOutput | None], None] | None = None,
    smooth: bool = False,
) -> RunResult:
    """Run the estimator over a whole drive; one track row per speed-sensor step.

    on_sample(sample, out): called after every input sample with the engine's
    output for it (None for non-speed samples), e.g. to record a trace.
    smooth: run the RTS smoother's backward pass after the forward filter (rtkdr.core.smoother; ekf fusion only):
    the track then holds the smoothed pose and std.
    """
    params = params or params_for_drive(drive)
    if not drive.gnss or not drive.wheels:
        from rtkdr.io.missing import missing_stream_message

        raise RunError(missing_stream_message(drive, "gnss" if not drive.gnss else "wheels"))
    plane = plane_for(drive, params)
    notes: list[str] = []
    engine_cls, note = select_engine()  # compiled when built (make fast), same results
    if note:
        notes.append(note)
    graph = smooth and params.graph.smoother == "graph"
    if graph or params.fusion.method == "graph":
        _require_gtsam("--smooth (graph.smoother = graph)" if graph else "fusion.method = graph")
    if smooth and not graph and params.fusion.method == "graph":
        raise RunError("graph.smoother = rts needs fusion.method = ekf: the RTS pass smooths the Kalman filter")
    # fusion.method = graph: the causal factor graph, this engine inside it
    engine = new_engine(params, calibration, engine_cls, smoother=smooth and not graph, record_odometry=graph)
    cal0 = engine.calibration()
    n_total = len(drive.gnss) + len(drive.wheels) + len(drive.yaw_rate) + len(drive.imu)
    steps = []
    add = engine.add
    t0 = time.perf_counter()
    n = 0
    with paused_gc():  # one StepOutput per speed step is kept: the collector would walk them again and again
        samples = merged_samples(drive, plane, notes)
        if on_sample is None and isinstance(samples, list):
            # the plain replay: map() drives the engine in chunks (no Python loop body per sample);
            # a StepOutput is a non-empty tuple, so filter(None) keeps exactly the steps
            for i in range(0, len(samples), PROGRESS_EVERY):
                steps.extend(filter(None, map(add, samples[i:i + PROGRESS_EVERY])))
                n = min(i + PROGRESS_EVERY, len(samples))
                if progress is not None and n % PROGRESS_EVERY == 0:
                    progress(n / max(n_total, 1))
        else:
            for n, sample in enumerate(samples, start=1):
                out = add(sample)
                if out is not None:
                    steps.append(out)
                if on_sample is not None:
                    on_sample(sample, out)
                if progress is not None and n % PROGRESS_EVERY == 0:
                    progress(n / max(n_total, 1))
    if progress is not None:
        progress(1.0)
    notes.extend(engine.calibration_notes())
    cal_end = engine.calibration()
    if graph:
        from rtkdr.graph.smooth import smooth_steps

        steps, cal_end, graph_notes, _ = smooth_steps(steps, engine.odometry_record(), engine.fix_verdicts(), drive.gnss,
                                                      gnss_positions(drive, plane), params, cal0, calibration is not None,
                                                      course_grid_yaw(drive, plane))
        notes.extend(graph_notes)
    elif smooth:
        from rtkdr.core.smoother import apply

        steps = apply(steps, engine.smoothed())
        notes.append("smoothed: forward Kalman filter, then the RTS backward pass (docs/algorithm.md, Smoother)")
    wall = time.perf_counter() - t0  # the estimation, the offline smoothing included
    return RunResult(
        drive_name=drive.name,
        track=track_from_steps(steps, plane),
        plane=plane,
        params=params,
        calibration_start=cal0,
        calibration_end=cal_end,
        engine_rejections=dict(engine.rejections),
        read_reports=drive.reports,
        notes=notes,
        n_samples=n,
        wall_s=wall,
        calibration_end_std=(steps[-1].yaw_offset_std_rps, steps[-1].wheel_scale_std) if steps else (math.nan, math.nan),
    )


_DTYPES = {schema.Kind.FLOAT: float, schema.Kind.BOOL: bool, schema.Kind.TEXT: object}


def track_from_steps(steps: list, plane: Plane) -> Track:
    """Columns of StepOutputs -> a Track with geodetic positions and true headings."""
    if not steps:
        empty = np.zeros(0)
        cols = {f: empty for f in STEP_FIELDS}
    else:
        # straight into arrays of the schema's kind (a zip(*steps) transpose of 78,000 tuples costs three
        # times as much): the float fields of every step in one pass (a (n, k) block, then its columns), the
        # flags in another, the text fields one by one; fields the track does not hold (yaw_rad) are floats
        kinds = {c.field: c.kind for c in schema.TRACK}
        n = len(steps)
        cols = {}
        for dtype in (float, bool):
            idx = [i for i, f in enumerate(STEP_FIELDS) if _DTYPES[kinds.get(f, schema.Kind.FLOAT)] is dtype]
            values = chain.from_iterable(map(itemgetter(*idx), steps)) if len(idx) > 1 else map(itemgetter(*idx), steps)
            block = np.fromiter(values, dtype=dtype, count=n * len(idx))
            for i, column in zip(idx, block.reshape(n, len(idx)).T.copy()):
                cols[STEP_FIELDS[i]] = column
        for i, f in enumerate(STEP_FIELDS):
            if f not in cols:
                cols[f] = np.fromiter(map(itemgetter(i), steps), dtype=object, count=n)
    east = np.asarray(cols["east_m"], dtype=float)
    north = np.asarray(cols["north_m"], dtype=float)
    lat, lon = plane.to_geodetic(east, north) if len(east) else (east, east)
    heading = plane.true_heading_deg(np.asarray(cols["yaw_rad"], dtype=float), lat, lon) if len(east) else east
    values = {c.field: np.asarray(cols[c.field], dtype=_DTYPES[c.kind]) for c in schema.TRACK if c.field in cols}
    values.update(lat_deg=lat, lon_deg=lon, heading_deg=heading, east_m=east, north_m=north)
    return Track(**values)


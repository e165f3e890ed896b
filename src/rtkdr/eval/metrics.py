"""Track accuracy against a reference, as the paper reports it (section 4).

At every reference epoch the track is interpolated in time (no position where
the two track samples around the epoch are more than ``max_gap_s`` apart, or
either is missing); the error vector, in the reference's plane, is split into
lateral (cross-track, positive LEFT of the reference heading) and
longitudinal (along-track, positive AHEAD) parts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rtkdr.io.drive import Reference, Segment
from rtkdr.io.projection import Plane
from rtkdr.io.track import Track

MAX_GAP_S = 1.0  # track samples further apart than this are not interpolated across
DRIFT_LABELS = ("tunnel", "outage", "fault:gnss-off")  # segments without GNSS: error growth vs distance
SIGMA_FACTORS = (1.0, 3.0)
PERCENTILES = (68.0, 95.0)


@dataclass(frozen=True)
class ErrorStats:
    """Statistics of one error component [m]; mean/p68/p95/max of |error|, rms of the error."""

    n: int
    mean_m: float
    rms_m: float
    p68_m: float
    p95_m: float
    max_m: float

    @classmethod
    def of(cls, err: np.ndarray) -> "ErrorStats":
        err = err[np.isfinite(err)]
        if len(err) == 0:
            return cls(0, math.nan, math.nan, math.nan, math.nan, math.nan)
        a = np.abs(err)
        p68, p95 = np.percentile(a, PERCENTILES)
        return cls(len(a), float(a.mean()), float(np.sqrt(np.mean(err * err))), float(p68), float(p95), float(a.max()))


@dataclass(frozen=True)
class DriftStats:
    """Error growth through one tunnel/outage segment: max horizontal error vs its length."""

    label: str
    t_start_s: float
    t_end_s: float
    length_m: float
    max_error_m: float
    end_error_m: float
    drift_pct: float  # max horizontal error / length x 100
    coverage: float


@dataclass(frozen=True)
class GapStats:
    """Times without a position between consecutive track positions longer than the stream's gap limit."""

    gap_limit_s: float
    n_gaps: int
    max_gap_s: float  # longest gap [s] (nan: none)
    max_gap_driven_m: float  # distance the reference drove during the longest gap (nan: no reference)
    total_gap_s: float


@dataclass(frozen=True)
class SegmentMetrics:
    label: str
    n_epochs: int
    coverage: float
    lateral: ErrorStats
    horizontal: ErrorStats
    length_m: float = math.nan  # reference distance driven in the label's segments


@dataclass(frozen=True)
class TrackMetrics:
    """Everything ``rtkdr eval`` reports for one track."""

    name: str
    n_reference: int
    coverage: float  # share of reference epochs with a track position
    lateral: ErrorStats
    longitudinal: ErrorStats
    horizontal: ErrorStats
    within_1sigma: float  # share of covered epochs with horizontal error <= 1 x h_std_m (nan: no std)
    within_3sigma: float
    max_step_m: float  # largest jump between consecutive track positions no further apart than the gap limit
    max_step_excess_m: float  # largest such jump minus the distance the reference drove in that time
    segments: dict[str, SegmentMetrics] = field(default_factory=dict)
    drift: list[DriftStats] = field(default_factory=list)
    gaps: "GapStats | None" = None  # consecutive positions further apart in time than the gap limit
    epochs: str = "own"  # "own": every epoch the track covers; "common": only where every compared track has a position


@dataclass(frozen=True)
class Evaluation:
    """The fused track beside the GNSS-only baseline (the drive's own fixes).

    ``fused`` / ``rtk_only`` are scored on every epoch each covers;
    ``fused_common`` / ``baseline_common`` only on the epochs where both have a
    position (``n_common``), which is the fair comparison the tables show.
    ``rtk_only.name`` says what the baseline is (named after the drive's fix
    classes, e.g. "GNSS only (single point)"), ``fused.name`` what the track
    fused ("GNSS+DR", or "RTK+DR" on an RTK drive; ``rtkdr.eval.labels``);
    ``baseline_faults`` the --fault specs applied to the baseline.
    """

    drive: str
    fused: TrackMetrics
    rtk_only: TrackMetrics
    fused_common: TrackMetrics | None = None
    baseline_common: TrackMetrics | None = None
    n_common: int = 0
    baseline_faults: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def baseline_name(self) -> str:
        return self.rtk_only.name

    @property
    def fused_name(self) -> str:
        return self.fused.name


@dataclass(frozen=True)
class ErrorSeries:
    """Per-reference-epoch errors (shape (n,)), for plots; nan where the track has no position."""

    t_s: np.ndarray
    distance_m: np.ndarray  # cumulative reference distance
    lateral_m: np.ndarray
    longitudinal_m: np.ndarray
    horizontal_m: np.ndarray
    h_std_m: np.ndarray


def interpolate_track(track: Track, t_s: np.ndarray, east: np.ndarray, north: np.ndarray, max_gap_s: float = MAX_GAP_S):
    """Track positions (and h_std) at times ``t_s``; nan across gaps or missing samples."""
    tt = track.t_s
    n_out = len(t_s)
    nan = np.full(n_out, math.nan)
    if len(tt) < 2:
        return nan, nan.copy(), nan.copy()
    i = np.searchsorted(tt, t_s, side="right")
    ok = (i > 0) & (i < len(tt))
    i0 = np.clip(i - 1, 0, len(tt) - 1)
    i1 = np.clip(i, 0, len(tt) - 1)
    exact = (i > 0) & (tt[i0] == t_s)
    span = tt[i1] - tt[i0]
    ok &= span <= max_gap_s
    ok |= exact
    w = np.where(span > 0, (t_s - tt[i0]) / np.where(span > 0, span, 1.0), 0.0)
    w = np.where(exact, 0.0, w)

    def lerp(a):
        return np.where(ok, a[i0] + w * (a[i1] - a[i0]), math.nan)

    return lerp(east), lerp(north), lerp(track.h_std_m)


def reference_grid(reference: Reference, plane: Plane) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Reference east/north [m], grid yaw [rad] and cumulative distance [m]."""
    e, n = plane.to_grid(reference.lat_deg, reference.lon_deg)
    yaw_from_pos = np.arctan2(np.gradient(n), np.gradient(e)) if len(e) > 1 else np.zeros(len(e))
    if np.isfinite(reference.heading_deg).any():
        yaw = plane.grid_yaw_rad(reference.heading_deg, reference.lat_deg, reference.lon_deg)
        yaw = np.where(np.isfinite(yaw), yaw, yaw_from_pos)
    else:
        yaw = yaw_from_pos
    dist = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(e), np.diff(n)))])
    return e, n, yaw, dist


def error_series(track: Track, reference: Reference, plane: Plane, max_gap_s: float = MAX_GAP_S) -> ErrorSeries:
    re, rn, ryaw, rdist = reference_grid(reference, plane)
    te, tn = plane.to_grid(track.lat_deg, track.lon_deg)
    pe, pn, std = interpolate_track(track, reference.t_s, te, tn, max_gap_s)
    de, dn = pe - re, pn - rn
    c, s = np.cos(ryaw), np.sin(ryaw)
    lon = c * de + s * dn
    lat = -s * de + c * dn
    return ErrorSeries(reference.t_s, rdist, lat, lon, np.hypot(de, dn), std)


def _within(err: np.ndarray, std: np.ndarray, k: float) -> float:
    ok = np.isfinite(err) & np.isfinite(std)
    return float(np.mean(err[ok] <= k * std[ok])) if ok.any() else math.nan


def _steps(track: Track, plane: Plane, reference: Reference | None, gap_limit_s: float) -> tuple[float, float, GapStats]:
    """Largest step and step-minus-driven [m] between consecutive positions at most ``gap_limit_s`` apart, and the gaps.

    Consecutive means consecutive rows that have a position; rows without one
    are skipped, so a dropout shows as a gap, not as a step.
    """
    e, n = plane.to_grid(track.lat_deg, track.lon_deg)
    ok = np.isfinite(e) & np.isfinite(n)
    e, n, t = e[ok], n[ok], np.asarray(track.t_s, float)[ok]
    have_ref = reference is not None and len(reference.t_s) >= 2
    rdist = reference_grid(reference, plane)[3] if have_ref else None

    def driven(t0, t1):
        if rdist is None:
            return np.full(len(t0), math.nan)
        return np.abs(np.interp(t1, reference.t_s, rdist) - np.interp(t0, reference.t_s, rdist))

    dt = np.diff(t)
    is_gap = dt > gap_limit_s
    gd = dt[is_gap]
    if len(gd):
        k = int(np.argmax(gd))
        t0g, t1g = t[:-1][is_gap], t[1:][is_gap]
        gaps = GapStats(gap_limit_s, int(len(gd)), float(gd[k]), float(driven(t0g[k:k + 1], t1g[k:k + 1])[0]), float(gd.sum()))
    else:
        gaps = GapStats(gap_limit_s, 0, math.nan, math.nan, 0.0)
    pair = ~is_gap
    if not pair.any():
        return math.nan, math.nan, gaps
    step = np.hypot(np.diff(e), np.diff(n))[pair]
    excess = step - driven(t[:-1][pair], t[1:][pair])
    return float(step.max()), (float(np.nanmax(excess)) if np.isfinite(excess).any() else math.nan), gaps


def evaluate_track(
    name: str,
    track: Track,
    reference: Reference,
    segments: list[Segment],
    plane: Plane,
    gap_limit_s: float = MAX_GAP_S,
    epochs: np.ndarray | None = None,
) -> TrackMetrics:
    """Metrics of ``track`` at the reference epochs.

    gap_limit_s: the track's stream gap limit [s]: positions further apart are a gap, not a step.
    epochs: boolean mask of shape (n_reference,): error statistics only on these
    epochs (e.g. where every compared track has a position); coverage, gaps,
    steps and drift stay the track's own.
    """
    s = error_series(track, reference, plane)
    covered = np.isfinite(s.horizontal_m)
    own = s
    if epochs is not None:
        keep = np.asarray(epochs, bool)
        s = ErrorSeries(s.t_s, s.distance_m, *(np.where(keep, a, math.nan) for a in (s.lateral_m, s.longitudinal_m, s.horizontal_m, s.h_std_m)))
    seg_metrics: dict[str, SegmentMetrics] = {}
    for label in sorted({seg.label for seg in segments}):
        mask = np.zeros(len(s.t_s), bool)
        for seg in segments:
            if seg.label == label:
                mask |= (s.t_s >= seg.t_start_s) & (s.t_s <= seg.t_end_s)
        if mask.any():
            length = sum(
                float(np.ptp(own.distance_m[m])) for seg in segments if seg.label == label
                for m in [(own.t_s >= seg.t_start_s) & (own.t_s <= seg.t_end_s)] if m.any()
            )
            seg_metrics[label] = SegmentMetrics(
                label, int(mask.sum()), float(covered[mask].mean()), ErrorStats.of(s.lateral_m[mask]), ErrorStats.of(s.horizontal_m[mask]),
                length_m=length,
            )
    drift = []
    for seg in segments:
        if seg.label not in DRIFT_LABELS:
            continue
        mask = (s.t_s >= seg.t_start_s) & (s.t_s <= seg.t_end_s)
        if not mask.any():
            continue
        length = float(own.distance_m[mask].max() - own.distance_m[mask].min())
        err = own.horizontal_m[mask]
        fin = err[np.isfinite(err)]
        max_err = float(fin.max()) if len(fin) else math.nan
        end_err = float(err[-1]) if len(err) else math.nan
        drift.append(DriftStats(seg.label, seg.t_start_s, seg.t_end_s, length, max_err, end_err,
                                100.0 * max_err / length if length > 0 else math.nan, float(np.isfinite(err).mean())))
    max_step, excess, gaps = _steps(track, plane, reference, gap_limit_s)
    return TrackMetrics(
        name=name,
        n_reference=len(s.t_s),
        coverage=float(covered.mean()) if len(covered) else math.nan,
        lateral=ErrorStats.of(s.lateral_m),
        longitudinal=ErrorStats.of(s.longitudinal_m),
        horizontal=ErrorStats.of(s.horizontal_m),
        within_1sigma=_within(s.horizontal_m, s.h_std_m, SIGMA_FACTORS[0]),
        within_3sigma=_within(s.horizontal_m, s.h_std_m, SIGMA_FACTORS[1]),
        max_step_m=max_step,
        max_step_excess_m=excess,
        segments=seg_metrics,
        drift=drift,
        gaps=gaps,
        epochs="own" if epochs is None else "common",
    )

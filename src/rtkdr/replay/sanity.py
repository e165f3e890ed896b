"""Can a run's result be right? Checks on its input before the estimation and on its track after (issue 26).

A run whose output cannot be right must not end with exit code 0: a track
with no position, GNSS and the speed sensor from different times, a fused
track far from a GNSS that agrees with itself. Each check is a pure function
returning :class:`Finding` records (a :class:`CheckKind`, a
:class:`Severity` and a one-line message); the CLI only prints them and
exits (``rtkdr run``: 3 on an error, and on a warning with ``--strict``).

Before the estimation (:func:`drive_findings`, :func:`fault_findings`):
every fix fix type 0, no time overlap between GNSS and the speed sensor, a
stream that starts or ends long before the others, a ``--fault`` window
outside the drive. After it (:func:`track_findings`): no position at all,
the fused position beyond a physical bound from a self-consistent run of
GNSS fixes for most of the drive (:func:`gnss_agreement`).
"""

from __future__ import annotations

import datetime as dt
import math
from collections import Counter
from dataclasses import dataclass
from enum import StrEnum
from operator import itemgetter
from typing import Iterable, Sequence

import numpy as np

from rtkdr.core.types import Fix, Mode

# A stream is "long" short of the others when it starts or ends more than both of these before them:
# five of its own sample periods (one or two samples lost at a log's end are not a stopped stream) and 2 s
# (loggers open and close their streams up to a second or so apart: on the bundled comma drive the GNSS
# ends 0.4 s before the CAN; a 1 Hz receiver's last fix can come up to 1 s early). More is a cut file, a
# sensor or bus that went silent, or a receiver that started late.
SHORT_STREAM_PERIODS = 5.0
SHORT_STREAM_MIN_S = 2.0

# The fused position against the GNSS (gnss_agreement). A fix belongs to a self-consistent run when the
# chord to its neighbour implies a speed a car can have: at most CAR_MAX_SPEED_MPS (250 km/h, beyond any road
# car's cruising speed) plus the chord noise two fixes' errors can add (CHORD_NOISE_M, and three times their
# reported std). A run shorter than MIN_RUN_FIXES fixes is not evidence.
CAR_MAX_SPEED_MPS = 70.0
CHORD_NOISE_M = 5.0
MAX_LINK_GAP_S = 5.0  # fixes further apart start a new run (a tunnel, an outage)
MIN_RUN_FIXES = 5
# The fused position may be this far from a consistent fix and still be right:
# - FLOOR_M: a single-point fix errs by metres to 10s of metres in a street; the lever arm is ~1-3 m;
# - STD_FACTOR x the fix's reported 1-sigma std: 5 sigma is beyond noise for any honest receiver;
# - LATENCY_S x the speed: an unestimated receiver latency up to 0.5 s puts the fix behind the car;
# - DR_DRIFT_FRACTION x the distance driven since the last fix within the first two: while the fusion
#   rejects fixes it dead-reckons, and DR drifts 0.5-1 % of the distance calibrated (docs/faults.md, comma)
#   and up to 5.4 % through the 2.5 km simulated tunnel with single fixes (docs/algorithm.md); 6 % bounds both.
FLOOR_M = 10.0
STD_FACTOR = 5.0
LATENCY_S = 0.5
DR_DRIFT_FRACTION = 0.06
MAX_TRACK_GAP_S = 1.0  # the track is not interpolated between rows further apart than this
FAR_SHARE = 0.5  # "for most of the drive": more than half of the compared fixes beyond the bound
MIN_COMPARED = 10  # fewer compared fixes say nothing either way


class Severity(StrEnum):
    ERROR = "error"  # the result cannot be right: rtkdr run exits 3
    WARNING = "warning"  # said in the summary; an error under --strict


class CheckKind(StrEnum):
    NO_FIX = "no-fix"  # every fix has fix type 0: no position to fuse
    NO_OVERLAP = "no-overlap"  # GNSS and the speed sensor share no time (GNSS from another day)
    SHORT_STREAM = "short-stream"  # a stream starts or ends long before the others
    FAULT_OUTSIDE = "fault-outside"  # a --fault window (partly) outside the drive
    NO_POSITION = "no-position"  # the track has no position at all
    FAR_FROM_GNSS = "far-from-gnss"  # the fused position far from self-consistent GNSS for most of the drive
    TRACK_OTHER_DRIVE = "track-other-drive"  # eval: the track has no time or place in common with the reference
    REFERENCE_OTHER_DRIVE = "reference-other-drive"  # eval: the drive's own GNSS is far from its reference


@dataclass(frozen=True)
class Finding:
    kind: CheckKind
    severity: Severity
    message: str

    @property
    def is_error(self) -> bool:
        return self.severity == Severity.ERROR


@dataclass(frozen=True)
class StreamSpan:
    """One input stream's time span: its name (gnss, wheels, yaw_rate, imu), the file(s) it came from, the
    number of samples, first and last stamp [s] and median sample period [s] (nan: fewer than 2 distinct times)."""

    name: str
    source: str
    n: int
    t_first_s: float
    t_last_s: float
    period_s: float


@dataclass(frozen=True)
class GnssAgreement:
    """The fused track against the self-consistent GNSS fixes: how many were compared (fused position at the
    fix's time), how many lay beyond the bound, the median distance [m]."""

    n_consistent: int
    n_compared: int
    n_far: int
    median_distance_m: float

    @property
    def far_share(self) -> float:
        return self.n_far / self.n_compared if self.n_compared else 0.0


INPUT_STREAMS = ("gnss", "wheels", "yaw_rate", "imu")
UNIX_AFTER_S = 1e9  # a stamp after 2001-09-09 reads as unix time (drive_format.md: t_s is unix UTC where known)


def errors(findings: Iterable[Finding]) -> list[Finding]:
    return [f for f in findings if f.is_error]


def warnings(findings: Iterable[Finding]) -> list[Finding]:
    return [f for f in findings if not f.is_error]


# ---------------------------------------------------------------------- before the estimation
def stream_spans(drive) -> tuple[StreamSpan, ...]:
    """The spans of a loaded :class:`rtkdr.io.drive.Drive`'s input streams (only those with samples)."""
    from rtkdr.io.drive import table_file

    spans = []
    for name in INPUT_STREAMS:
        samples = getattr(drive, name)
        if not samples:
            continue
        t = np.fromiter(map(itemgetter(0), samples), dtype=float, count=len(samples))  # t_s is every record's first field
        t = t[np.isfinite(t)]
        if t.size == 0:
            continue
        table = table_file(drive.folder, f"{name}.csv")
        steps = np.diff(t)  # the streams are time-ordered (a swapped pair only adds one negative step, dropped here)
        steps = steps[steps > 0]
        spans.append(StreamSpan(name=name, source=table.name if table is not None else f"{name} (raw logs)", n=int(t.size),
                                t_first_s=float(t.min()), t_last_s=float(t.max()),
                                period_s=float(np.median(steps)) if steps.size else math.nan))
    return tuple(spans)


def inventory_spans(inv) -> tuple[StreamSpan, ...]:
    """The same spans from an :class:`rtkdr.io.inventory.DriveInventory` (what ``rtkdr info`` has)."""
    return tuple(
        StreamSpan(name=s.name, source=", ".join(s.sources) or s.name, n=s.n, t_first_s=s.t_first_s, t_last_s=s.t_last_s,
                   period_s=1.0 / s.rate_hz if math.isfinite(s.rate_hz) and s.rate_hz > 0 else math.nan)
        for s in inv.streams if s.name in INPUT_STREAMS
    )


def drive_findings(drive) -> tuple[Finding, ...]:
    """:func:`input_findings` of a loaded drive."""
    n_no_fix = sum(1 for g in drive.gnss if g.fix == Fix.NONE)
    return input_findings(stream_spans(drive), n_fixes=len(drive.gnss), n_no_fix=n_no_fix)


def input_findings(spans: Sequence[StreamSpan], n_fixes: int, n_no_fix: int) -> tuple[Finding, ...]:
    """Every fix of type 0, GNSS and the speed sensor without a common time, a stream short of the others.

    n_fixes: GNSS records; n_no_fix: those with fix type 0 (no position).
    """
    out: list[Finding] = []
    by_name = {s.name: s for s in spans}
    gnss, wheels = by_name.get("gnss"), by_name.get("wheels")
    if gnss is not None and n_fixes and n_no_fix == n_fixes:
        out.append(Finding(CheckKind.NO_FIX, Severity.ERROR,
                           f"every fix in {gnss.source} ({n_fixes}) is fix type 0 (no fix): there is no position to fuse"))
    if gnss is not None and wheels is not None and (gnss.t_last_s < wheels.t_first_s or wheels.t_last_s < gnss.t_first_s):
        first, second = (gnss, wheels) if gnss.t_last_s < wheels.t_first_s else (wheels, gnss)
        apart = second.t_first_s - first.t_last_s
        out.append(Finding(CheckKind.NO_OVERLAP, Severity.ERROR,
                           f"no time overlap between {gnss.source} {span_text(gnss)} and {wheels.source} {span_text(wheels)}: "
                           f"{first.source} ends {duration_text(apart)} before {second.source} starts (GNSS from another day or "
                           "drive, or one clock in other units?)"))
        return tuple(out)  # every stream would also read as short of the others: the overlap is the finding
    out.extend(short_stream_findings(spans))
    return tuple(out)


def short_stream_findings(spans: Sequence[StreamSpan]) -> list[Finding]:
    """A warning for each stream that starts or ends long (SHORT_STREAM_*) before the other streams."""
    if len(spans) < 2:
        return []
    out = []
    for s in spans:
        others = [o for o in spans if o is not s]
        last = max(others, key=lambda o: o.t_last_s)
        first = min(others, key=lambda o: o.t_first_s)
        limit = max(SHORT_STREAM_MIN_S, SHORT_STREAM_PERIODS * s.period_s if math.isfinite(s.period_s) else 0.0)
        if last.t_last_s - s.t_last_s > limit:
            out.append(Finding(CheckKind.SHORT_STREAM, Severity.WARNING,
                               f"{s.source} ends {last.t_last_s - s.t_last_s:.1f} s before {last.source} "
                               f"(at {clock_text(s.t_last_s)}, {last.source} at {clock_text(last.t_last_s)}): "
                               "a cut file or a sensor that went silent? the rest of the drive runs without it"))
        if s.t_first_s - first.t_first_s > limit:
            out.append(Finding(CheckKind.SHORT_STREAM, Severity.WARNING,
                               f"{s.source} starts {s.t_first_s - first.t_first_s:.1f} s after {first.source} "
                               f"(at {clock_text(s.t_first_s)}, {first.source} at {clock_text(first.t_first_s)}): "
                               "the start of the drive runs without it"))
    return out


def fault_findings(faults: Sequence, duration_s: float) -> tuple[Finding, ...]:
    """--fault windows (:class:`rtkdr.faults.Fault`, seconds from the drive start) against the drive's span
    [0, duration_s]: entirely outside is an error (the fault would silently do nothing), partly outside a warning."""
    out = []
    for f in faults:
        a, b = f.t_start_s, f.t_end_s
        window = f"--fault {f.name}@{a:g}:{b:g}"
        if b < 0.0 or a > duration_s:
            out.append(Finding(CheckKind.FAULT_OUTSIDE, Severity.ERROR,
                               f"{window} is outside the drive (0 .. {duration_s:.1f} s from its start): it would change nothing"))
        elif a < 0.0 or (b > duration_s and f.name != "stream-stops"):  # stream-stops runs to the end anyway
            out.append(Finding(CheckKind.FAULT_OUTSIDE, Severity.WARNING,
                               f"{window} reaches outside the drive (0 .. {duration_s:.1f} s from its start): "
                               f"it covers {max(a, 0.0):g} .. {min(b, duration_s):.1f} s"))
    return tuple(out)


# ---------------------------------------------------------------------- after the estimation
def track_findings(drive, track, plane, rejections: dict[str, int] | None = None) -> tuple[Finding, ...]:
    """No position at all, or the fused position far from the self-consistent GNSS for most of the drive.

    track: the run's :class:`rtkdr.io.track.Track` (east_m/north_m in ``plane``, the run's plane);
    rejections: the engine's counts, to name why a track has no position.
    """
    lat, lon = np.asarray(track.lat_deg, float), np.asarray(track.lon_deg, float)
    # an init row may hold the first fix while the estimator waits for a heading: a position it never started from
    started = np.asarray(track.mode, dtype=object) != Mode.INIT
    if len(track) == 0 or not (np.isfinite(lat) & np.isfinite(lon) & started).any():
        return (no_position_finding(len(track), rejections or {}, np.asarray(track.gnss_reject_reason, dtype=object).tolist()),)
    fixes = [g for g in drive.gnss if g.fix != Fix.NONE]
    if len(fixes) < MIN_RUN_FIXES:
        return ()
    e, n = plane.fixes_to_grid(fixes)
    agree = gnss_agreement(np.array([g.t_s for g in fixes]), e, n, np.array([g.h_std_m for g in fixes]),
                           np.asarray(track.t_s, float), np.asarray(track.east_m, float), np.asarray(track.north_m, float))
    if agree.n_compared >= MIN_COMPARED and agree.far_share > FAR_SHARE:
        return (Finding(CheckKind.FAR_FROM_GNSS, Severity.ERROR,
                        f"the fused position is beyond a physical bound (max({FLOOR_M:g} m + {LATENCY_S:g} s x speed, "
                        f"{STD_FACTOR:g} x the fix's std, {100 * DR_DRIFT_FRACTION:g} % of the distance since the last agreeing fix)) "
                        f"from {100 * agree.far_share:.0f} % of the {agree.n_compared} self-consistent GNSS fixes "
                        f"(median {agree.median_distance_m:,.1f} m): the fusion went astray (a yaw-rate sign or unit, a wheel-speed "
                        "unit? see the warnings above)"),)
    return ()


def no_position_finding(n_rows: int, rejections: dict[str, int], row_reasons: Sequence[str] = ()) -> Finding:
    """Why a track has no position: the GNSS reason most of its rows give, else the engine's most counted one."""
    if n_rows == 0:
        return Finding(CheckKind.NO_POSITION, Severity.ERROR, "the track is empty: no speed-sensor step gave a row")
    reasons = Counter(r for r in row_reasons if r)
    top = reasons.most_common(1)[0] if reasons else max(rejections.items(), key=lambda kv: kv[1]) if rejections else None
    why = f"; why, as the {'rows' if reasons else 'estimator'} say: {top[0]} ({top[1]} {'rows' if reasons else 'times'})" if top else ""
    return Finding(CheckKind.NO_POSITION, Severity.ERROR,
                   f"the track has no position at all (all {n_rows} rows are mode init: the estimator never started){why}")


def gnss_agreement(
    fix_t_s: np.ndarray,
    fix_east_m: np.ndarray,
    fix_north_m: np.ndarray,
    fix_std_m: np.ndarray,
    track_t_s: np.ndarray,
    track_east_m: np.ndarray,
    track_north_m: np.ndarray,
) -> GnssAgreement:
    """Compare a track with the self-consistent GNSS fixes; every array 1-D, positions in one plane [m].

    fix_*: shape (m,), the fixes with a position (std nan: not reported); track_*: shape (n,), time-ordered
    rows (nan: no position). A fix is in a self-consistent run when its chords to its neighbours imply a
    speed a car can have (CAR_MAX_SPEED_MPS) and the run has MIN_RUN_FIXES fixes; its bound is the module's
    physical one (FLOOR_M, STD_FACTOR, LATENCY_S, DR_DRIFT_FRACTION).
    """
    t, e, n, std = (np.asarray(a, float) for a in (fix_t_s, fix_east_m, fix_north_m, fix_std_m))
    ok = np.isfinite(t) & np.isfinite(e) & np.isfinite(n)
    order = np.argsort(t[ok], kind="stable")
    t, e, n, std = (a[ok][order] for a in (t, e, n, std))
    std = np.where(np.isfinite(std) & (std > 0), std, 0.0)
    if t.size < MIN_RUN_FIXES:
        return GnssAgreement(0, 0, 0, math.nan)
    dt_s = np.diff(t)
    chord = np.hypot(np.diff(e), np.diff(n))
    linked, consistent = self_consistent(t, e, n, std)
    # distance driven along the fixes; a chord across a break counts no more than a car could drive
    along = np.concatenate([[0.0], np.cumsum(np.minimum(chord, CAR_MAX_SPEED_MPS * np.maximum(dt_s, 0.0)))])
    link_speed = np.where(linked, np.minimum(chord / np.where(dt_s > 0, dt_s, 1.0), CAR_MAX_SPEED_MPS), 0.0)
    speed = np.maximum(np.concatenate([[0.0], link_speed]), np.concatenate([link_speed, [0.0]]))
    pe, pn = track_at(t, np.asarray(track_t_s, float), np.asarray(track_east_m, float), np.asarray(track_north_m, float))
    dist = np.hypot(pe - e, pn - n)
    use = consistent & np.isfinite(dist)
    if not use.any():
        return GnssAgreement(int(consistent.sum()), 0, 0, math.nan)
    d, s = dist[use], along[use]
    static = np.maximum(FLOOR_M + LATENCY_S * speed[use], STD_FACTOR * std[use])
    agrees = d <= static
    # the distance since the last agreeing fix; before the first one no drift is allowed: the track starts from
    # a fix, so one that never came near the GNSS never had a position to drift from
    last = np.maximum.accumulate(np.where(agrees, s, -np.inf))
    last = np.where(np.isfinite(last), last, s)
    bound = np.maximum(static, DR_DRIFT_FRACTION * (s - last))
    return GnssAgreement(int(consistent.sum()), int(d.size), int((d > bound).sum()), float(np.median(d)))


def self_consistent(t_s: np.ndarray, east_m: np.ndarray, north_m: np.ndarray, std_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(linked (m-1,), consistent (m,)) for time-ordered fixes with a position (std 0: not reported): a chord is
    linked when it implies a speed a car can have (CAR_MAX_SPEED_MPS plus the chord noise, MAX_LINK_GAP_S at
    most); a fix is consistent when its run of linked fixes has MIN_RUN_FIXES of them."""
    dt_s = np.diff(t_s)
    chord = np.hypot(np.diff(east_m), np.diff(north_m))
    linked = (dt_s > 0) & (dt_s <= MAX_LINK_GAP_S) & (chord <= CAR_MAX_SPEED_MPS * dt_s + CHORD_NOISE_M + 3.0 * (std_m[:-1] + std_m[1:]))
    run_id = np.concatenate([[0], np.cumsum(~linked)])
    return linked, np.bincount(run_id)[run_id] >= MIN_RUN_FIXES


def track_at(t_s: np.ndarray, track_t_s: np.ndarray, east_m: np.ndarray, north_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The track's position at each time of ``t_s`` [s], linear between its two rows around it; nan where
    either row has no position, they lie more than MAX_TRACK_GAP_S apart, or the time is outside the track."""
    ok = np.isfinite(track_t_s)
    tt, te, tn = track_t_s[ok], east_m[ok], north_m[ok]
    nan = np.full(t_s.shape, math.nan)
    if tt.size < 2:
        return nan, nan.copy()
    j = np.clip(np.searchsorted(tt, t_s, side="right"), 1, tt.size - 1)
    i = j - 1
    inside = (t_s >= tt[0]) & (t_s <= tt[-1]) & (tt[j] - tt[i] <= MAX_TRACK_GAP_S)
    w = np.where(tt[j] > tt[i], (t_s - tt[i]) / np.where(tt[j] > tt[i], tt[j] - tt[i], 1.0), 0.0)
    pe = te[i] + w * (te[j] - te[i])
    pn = tn[i] + w * (tn[j] - tn[i])
    return np.where(inside, pe, nan), np.where(inside, pn, nan)


# ---------------------------------------------------------------------- wording
def clock_text(t_s: float) -> str:
    """A stamp as UTC when it reads as unix time (after 2001): ``2018-08-02 16:15:19.400 UTC``, else seconds."""
    if not math.isfinite(t_s):
        return "-"
    if t_s < UNIX_AFTER_S:
        return f"{t_s:.3f} s"
    return dt.datetime.fromtimestamp(t_s, tz=dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + " UTC"


def span_text(s: StreamSpan) -> str:
    """``[2018-08-02 16:14:48.439 .. 16:15:48.427 UTC]`` (the date once when both ends share it), or seconds."""
    a, b = clock_text(s.t_first_s), clock_text(s.t_last_s)
    if a.endswith(" UTC") and b.endswith(" UTC"):
        a = a.removesuffix(" UTC")
        b = b[11:] if b[:10] == a[:10] else b
    return f"[{a} .. {b}]"


def duration_text(seconds: float) -> str:
    if seconds >= 0.99 * 86400:
        return f"{seconds:,.1f} s ({seconds / 86400:.2f} days)"
    if seconds >= 3600:
        return f"{seconds:,.1f} s ({seconds / 3600:.1f} h)"
    return f"{seconds:,.1f} s"

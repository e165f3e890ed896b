"""Can an evaluation be right? A track (or a drive's own GNSS) from another drive is not a result (issue 26.2).

``rtkdr eval TRACK DRIVE`` with a track of another drive used to print a
lateral mean of millions of metres without comment. :func:`eval_findings`
says so instead (:class:`rtkdr.replay.sanity.Finding` records; the CLI exits 3
on an error): no time overlap between the track's positions and the
reference, or a median horizontal error beyond any plausible bound
(:data:`MAX_MEDIAN_ERROR_M`), for the track and for the drive's own GNSS
(the baseline: a reference.csv from another drive).
"""

from __future__ import annotations

import numpy as np

from rtkdr.eval.drive_eval import evaluation_plane, rtk_only_track
from rtkdr.eval.metrics import error_series
from rtkdr.io.drive import Drive
from rtkdr.io.track import Track
from rtkdr.replay.sanity import CheckKind, Finding, Severity, duration_text, span_text, StreamSpan

# The median horizontal error over a drive beyond which the track is not of this drive: a single-point fix errs
# by metres to 10s of metres, dead reckoning drifts at most ~6 % of the distance without GNSS (replay.sanity), so
# even a 10 km stretch bridged by DR alone stays within 600 m at its worst point, and its median far lower. A
# median of 1 km is another road, a track of another city is thousands of km.
MAX_MEDIAN_ERROR_M = 1000.0


def eval_findings(track: Track, drive: Drive) -> tuple[Finding, ...]:
    """Errors for a track that cannot be of this drive, and for a drive whose GNSS is not of its reference.

    Empty when the drive has no reference (the evaluation's own error says so).
    """
    ref = drive.reference
    if ref is None or len(ref.t_s) == 0:
        return ()
    t = np.asarray(track.t_s, float)
    have = np.isfinite(t) & np.isfinite(np.asarray(track.lat_deg, float)) & np.isfinite(np.asarray(track.lon_deg, float))
    r0, r1 = float(np.nanmin(ref.t_s)), float(np.nanmax(ref.t_s))
    if not have.any():
        return ()  # no position at all: the evaluation's note says so (nothing to compare, nothing wrong to print)
    t0, t1 = float(t[have].min()), float(t[have].max())
    if t1 < r0 or t0 > r1:
        apart = r0 - t1 if t1 < r0 else t0 - r1
        return (Finding(CheckKind.TRACK_OTHER_DRIVE, Severity.ERROR,
                        f"the track's positions {_span(t0, t1)} and the reference of {drive.name} {_span(r0, r1)} do not overlap in "
                        f"time ({duration_text(apart)} apart): the track is from another drive"),)
    plane = evaluation_plane(drive)
    out = []
    med = median_error_m(track, drive, plane)
    if med > MAX_MEDIAN_ERROR_M:
        out.append(Finding(CheckKind.TRACK_OTHER_DRIVE, Severity.ERROR,
                           f"the track's median horizontal error against the reference of {drive.name} is {med:,.0f} m "
                           f"(more than {MAX_MEDIAN_ERROR_M:,.0f} m, beyond any plausible error): the track is from another drive "
                           "or place"))
    if drive.gnss:
        base = median_error_m(rtk_only_track(drive), drive, plane)
        if base > MAX_MEDIAN_ERROR_M:
            out.append(Finding(CheckKind.REFERENCE_OTHER_DRIVE, Severity.ERROR,
                               f"the drive's own GNSS is {base:,.0f} m (median) from its reference.csv (more than "
                               f"{MAX_MEDIAN_ERROR_M:,.0f} m): the GNSS or the reference is from another drive"))
    return tuple(out)


def median_error_m(track: Track, drive: Drive, plane) -> float:
    """Median horizontal error [m] of ``track`` at the reference epochs it covers (nan: none)."""
    assert drive.reference is not None
    h = error_series(track, drive.reference, plane).horizontal_m
    h = h[np.isfinite(h)]
    return float(np.median(h)) if h.size else float("nan")


def _span(t0: float, t1: float) -> str:
    return span_text(StreamSpan(name="", source="", n=0, t_first_s=t0, t_last_s=t1, period_s=float("nan")))

"""Evaluate a track on a drive: the fused track beside the GNSS-only baseline, on the same epochs."""

from __future__ import annotations


import numpy as np

from rtkdr.core.types import Fix
from rtkdr.eval.labels import baseline_label, fused_label
from rtkdr.eval.metrics import Evaluation, error_series, evaluate_track
from rtkdr.io.drive import Drive
from rtkdr.io.projection import Plane
from rtkdr.io.track import Track

class EvalError(ValueError):
    pass


def baseline_name(drive: Drive) -> str:
    """The drive's own fixes named after their classes: "GNSS only (single point)", "GNSS only (RTK fixed + RTK float)" (eval.labels)."""
    return baseline_label(g.fix for g in drive.gnss)


def fused_name(drive: Drive) -> str:
    """A track fused on this drive: "RTK+DR" when most of its fixes are RTK fixed/float, else "GNSS+DR" (eval.labels)."""
    return fused_label(g.fix for g in drive.gnss)


def rtk_only_track(drive: Drive) -> Track:
    """The drive's own GNSS fixes as a track (fix 0 = no position), with the receiver's std."""
    fixes = [g for g in drive.gnss if g.fix != Fix.NONE]
    return Track.minimal(
        [g.t_s for g in fixes], [g.lat_deg for g in fixes], [g.lon_deg for g in fixes],
        h_std_m=[g.h_std_m for g in fixes], mode=["gnss"] * len(fixes),
    )


def evaluation_plane(drive: Drive) -> Plane:
    """A transverse Mercator centred on the reference: evaluation is independent of the run's plane."""
    ref = drive.reference
    if ref is None or len(ref.t_s) == 0:
        raise EvalError(f"{drive.folder}: no reference.csv: nothing to evaluate against")
    return Plane.for_drive("tm", np.asarray(ref.lat_deg), np.asarray(ref.lon_deg))


def time_overlap_note(track: Track, drive: Drive) -> str | None:
    """A warning when the track's time span and the drive's do not overlap (a track from another drive), else None."""
    t = np.asarray(track.t_s, float)
    t = t[np.isfinite(t)]
    if len(t) == 0:
        return "the track has no rows"
    ref = drive.reference
    spans = [drive.t_range_s] if any((drive.gnss, drive.wheels, drive.yaw_rate, drive.imu)) else []
    if ref is not None and len(ref.t_s):
        spans.append((float(ref.t_s[0]), float(ref.t_s[-1])))
    if not spans:
        return None
    d0, d1 = min(a for a, _ in spans), max(b for _, b in spans)
    if t.max() < d0 or t.min() > d1:
        return (f"the track ({t.min():.3f} .. {t.max():.3f} s) and the drive {drive.name} ({d0:.3f} .. {d1:.3f} s) "
                "do not overlap in time: is the track from another drive?")
    return None


def faulted_baseline_drive(drive: Drive, faults: tuple[str, ...]) -> Drive:
    """The drive with the same --fault specs the track was run with (same seed: the same faulted fixes)."""
    from rtkdr.faults import apply_faults, parse_fault

    t0, t1 = drive.t_range_s
    try:
        return apply_faults(drive, [parse_fault(f, t1 - t0) for f in faults])
    except ValueError as exc:
        raise EvalError(f"the track was run with --fault {' '.join(faults)}, which cannot be applied to {drive.name}: {exc}") from exc


def evaluate_drive(track: Track, drive: Drive, apply_track_faults: bool = True) -> Evaluation:
    """Metrics of ``track`` and of the GNSS-only baseline against the drive's reference.

    When the track records the --fault specs it was run with
    (``track.injected_faults``) and ``apply_track_faults``, the baseline is the
    drive's GNSS with the same faults, and the fault segments are scored too.
    """
    from rtkdr.replay import params_for_drive

    notes: list[str] = []
    overlap = time_overlap_note(track, drive)
    if overlap:
        notes.append(overlap)
    faults: tuple[str, ...] = ()
    if track.injected_faults:
        if apply_track_faults:
            drive = faulted_baseline_drive(drive, track.injected_faults)
            faults = track.injected_faults
            notes.append(f"baseline scored with the track's faults: {', '.join(faults)}")
        else:
            notes.append(f"the track was run with --fault {', '.join(track.injected_faults)}; the baseline is the unfaulted GNSS")
    plane = evaluation_plane(drive)
    ref = drive.reference
    assert ref is not None
    params = params_for_drive(drive)
    baseline = rtk_only_track(drive)
    base_name, track_name = baseline_name(drive), fused_name(drive)
    fused_gap, base_gap = params.vehicle.max_gap_s, params.gnss.max_epoch_gap_s
    common = np.isfinite(error_series(track, ref, plane).horizontal_m) & np.isfinite(error_series(baseline, ref, plane).horizontal_m)
    if not common.any():
        notes.append("no reference epoch where both the track and the baseline have a position: the same-epoch comparison is empty")
    return Evaluation(
        drive=drive.name,
        fused=evaluate_track(track_name, track, ref, drive.segments, plane, fused_gap),
        rtk_only=evaluate_track(base_name, baseline, ref, drive.segments, plane, base_gap),
        fused_common=evaluate_track(track_name, track, ref, drive.segments, plane, fused_gap, epochs=common),
        baseline_common=evaluate_track(base_name, baseline, ref, drive.segments, plane, base_gap, epochs=common),
        n_common=int(common.sum()),
        baseline_faults=faults,
        notes=tuple(notes),
    )

"""Evaluate a track on a drive: the fused track beside the RTK-only baseline."""

from __future__ import annotations

import numpy as np

from rtkdr.core.types import Fix
from rtkdr.eval.metrics import Evaluation, evaluate_track
from rtkdr.io.drive import Drive
from rtkdr.io.projection import Plane
from rtkdr.io.track import Track


class EvalError(ValueError):
    pass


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


def evaluate_drive(track: Track, drive: Drive) -> Evaluation:
    """Metrics of ``track`` and of the RTK-only baseline against the drive's reference."""
    plane = evaluation_plane(drive)
    ref = drive.reference
    assert ref is not None
    return Evaluation(
        drive=drive.name,
        fused=evaluate_track("RTK+DR", track, ref, drive.segments, plane),
        rtk_only=evaluate_track("RTK only", rtk_only_track(drive), ref, drive.segments, plane),
    )

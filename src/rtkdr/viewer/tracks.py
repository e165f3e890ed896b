"""The tracks a viewer shows: reference, the GNSS-only baseline, the fused track, another run.

A track CSV without the estimator's diagnostics reads back with zeros/nan in
those columns (:func:`rtkdr.io.track.read_track_csv`), so whether the file
really has them is read from its header and carried in :class:`ViewTrack`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rtkdr.io.drive import Drive
from rtkdr.io.errors import ReadReport
from rtkdr.io.track import Track, read_track_csv

DIAGNOSTIC_COLUMNS = ("slope_deg", "yaw_offset_dps", "mount_pitch_deg", "validation_error_m", "h_std_m", "mode")
TRUST_COLUMN = "gnss_trusted"


@dataclass(frozen=True)
class ViewTrack:
    """One track on the page. ``role``: reference | rtk | fused | other.

    ``has_trust`` / ``has_diagnostics``: the track really carries the
    estimator's ``gnss_trusted`` / internal-variable columns (a CSV without
    them reads back as zeros / nan, which must not be drawn as data).
    """

    name: str
    track: Track
    role: str
    has_trust: bool = False
    has_diagnostics: bool = False


def reference_track(drive: Drive) -> Track | None:
    """The drive's reference as a Track (positions and heading), or None."""
    ref = drive.reference
    if ref is None or len(ref.t_s) == 0:
        return None
    return Track.minimal(ref.t_s, ref.lat_deg, ref.lon_deg, heading_deg=ref.heading_deg)


def csv_columns(path: str | Path) -> tuple[str, ...]:
    """The header of a CSV table (first line that is not a # comment)."""
    with Path(path).open(encoding="utf-8") as f:
        for line in f:
            if line.strip() and not line.startswith("#"):
                return tuple(c.strip() for c in line.rstrip("\n").split(","))
    return ()


def track_from_csv(path: str | Path, name: str, role: str = "fused", report: ReadReport | None = None) -> ViewTrack:
    """A track CSV as a ViewTrack; trust and diagnostics only where the file has those columns."""
    cols = set(csv_columns(path))
    track = read_track_csv(path, report)
    return ViewTrack(name, track, role, has_trust=TRUST_COLUMN in cols,
                     has_diagnostics=any(c in cols for c in DIAGNOSTIC_COLUMNS if c != "mode"))


def run_track(track: Track, name: str = "GNSS+DR", role: str = "fused") -> ViewTrack:
    """A track straight from the estimator (``run_drive``): it has every diagnostics column.

    ``name``: what it fused, ``rtkdr.eval.fused_name(drive)`` ("RTK+DR" on an RTK drive); the default is true of any fused track.
    """
    return ViewTrack(name, track, role, has_trust=True, has_diagnostics=True)


def default_tracks(drive: Drive, runs: list[ViewTrack] | tuple[ViewTrack, ...] = ()) -> list[ViewTrack]:
    """The reference and the GNSS-only baseline (the drive's own fixes, named after them) when the drive has them, then ``runs``."""
    from rtkdr.eval import baseline_name, rtk_only_track

    out: list[ViewTrack] = []
    ref = reference_track(drive)
    if ref is not None:
        out.append(ViewTrack("reference", ref, "reference"))
    if drive.gnss:
        out.append(ViewTrack(baseline_name(drive), rtk_only_track(drive), "rtk"))
    return out + list(runs)

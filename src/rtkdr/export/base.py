"""What every exporter shares: the Exporter record, options, result, error."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from rtkdr.io.projection import Plane
from rtkdr.io.track import Track


class ExportError(ValueError):
    """The track cannot be written in the requested format (unknown suffix, no positions, ...)."""


@dataclass(frozen=True)
class ExportOptions:
    """What an exporter may use besides the track.

    plane: the drive's plane (``rtkdr export --drive``); exporters in the plane
    (TUM) use it for the exact grid yaw, else the track's own east_m/north_m
    with the meridian convergence taken as zero (true at the centre of the
    drive's default transverse Mercator).
    points: also write one point per row with its properties (GeoJSON, KML).
    fixes: the drive's GNSS fixes (``rtkdr export --drive``): MCAP takes each row's height and its std from
    them (without, the height is marked unknown).
    """

    plane: Plane | None = None
    points: bool = True
    fixes: tuple = ()


@dataclass(frozen=True)
class ExportResult:
    path: Path
    format_name: str
    n_written: int
    n_skipped: int  # rows without a position


@dataclass(frozen=True)
class Exporter:
    """One output format: its suffix, a name for messages, and its writer.

    write(track, path, options) writes the file and returns the number of rows written.
    """

    suffix: str
    name: str
    description: str
    write: Callable[[Track, Path, ExportOptions], int]


def has_position(track: Track) -> np.ndarray:
    """Boolean mask of shape (n,): rows with a finite lat/lon."""
    return np.isfinite(np.asarray(track.lat_deg, float)) & np.isfinite(np.asarray(track.lon_deg, float))

"""TUM trajectory format for evo (``evo_traj tum``, ``evo_ape tum``): ``t x y z qx qy qz qw`` per line.

Positions are in the drive's plane [m] (x east, y north, z 0: the track has
no height), the orientation is the yaw about z (counter-clockwise from grid
east) as a unit quaternion. With the drive's plane (``rtkdr export --drive``)
the true heading is turned into grid yaw with the plane's meridian
convergence; without it the convergence is taken as zero, which holds at the
centre of the drive's default transverse Mercator (a few arc-seconds within
the drive). Rows without a position or a heading (init) are not written.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rtkdr.export.base import Exporter, ExportError, ExportOptions, has_position
from rtkdr.io.track import Track


def grid_yaw_rad(track: Track, options: ExportOptions) -> np.ndarray:
    """Grid yaw [rad] of shape (n,) from the track's true compass heading."""
    if options.plane is not None:
        return options.plane.grid_yaw_rad(track.heading_deg, track.lat_deg, track.lon_deg)
    return np.mod(0.5 * np.pi - np.radians(np.asarray(track.heading_deg, float)) + np.pi, 2 * np.pi) - np.pi


def plane_xy(track: Track, options: ExportOptions) -> tuple[np.ndarray, np.ndarray]:
    east, north = np.asarray(track.east_m, float), np.asarray(track.north_m, float)
    if options.plane is not None:
        east, north = options.plane.to_grid(track.lat_deg, track.lon_deg)
    elif not np.isfinite(east).any():
        raise ExportError("the track has no east_m/north_m columns: give the drive (--drive DRIVE) to project it")
    return east, north


def write_tum(track: Track, path: Path, options: ExportOptions) -> int:
    east, north = plane_xy(track, options)
    yaw = grid_yaw_rad(track, options)
    ok = has_position(track) & np.isfinite(east) & np.isfinite(north) & np.isfinite(yaw)
    with path.open("w", encoding="utf-8") as f:
        f.write("# rtkdr fused track, TUM format: timestamp[s] x_east[m] y_north[m] z[m] qx qy qz qw (yaw about z)\n")
        for i in np.flatnonzero(ok).tolist():
            half = 0.5 * float(yaw[i])
            f.write(f"{track.t_s[i]:.6f} {east[i]:.4f} {north[i]:.4f} 0.0 0.0 0.0 {math.sin(half):.9f} {math.cos(half):.9f}\n")
    return int(ok.sum())


EXPORTER = Exporter(".tum", "TUM trajectory", "evo: t x y z qx qy qz qw in the drive's plane", write_tum)

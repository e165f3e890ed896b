"""The fixes the graph uses, as arrays: positions in the plane, per-axis std in the receiver's convention."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class FixArrays:
    """(F,) arrays: t_s (receiver stamp), east_m, north_m (antenna), fix (GGA code), std_east_m, std_north_m
    (1-sigma per axis, reported or the fix type's default), std_reported (the receiver gave one)."""

    t_s: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    fix: np.ndarray
    std_east_m: np.ndarray
    std_north_m: np.ndarray
    std_reported: np.ndarray
    refused: np.ndarray  # the causal run refused it for a reason against GNSS (3.3 validation, the gate)
    course_yaw_rad: np.ndarray  # the receiver's course over ground as a grid yaw [rad]; nan where it gives none
    speed_mps: np.ndarray  # the receiver's speed over ground [m/s]; nan where it gives none

    def __len__(self) -> int:
        return len(self.t_s)

    def take(self, keep: np.ndarray) -> "FixArrays":
        return FixArrays(**{k: getattr(self, k)[keep] for k in self.__dataclass_fields__})


def fix_arrays(gnss_fixes, positions, params, verdicts: list[tuple[float, ...]] | None = None,
               course_yaw_rad: np.ndarray | None = None) -> FixArrays:
    """From the drive's fixes (``rtkdr.core.types.GnssFix``) and their plane positions (``GnssPosition``, same order);
    verdicts: :meth:`rtkdr.core.Engine.fix_verdicts` (a fix stamped t refused by the causal run); course_yaw_rad:
    each fix's course as a grid yaw (the plane's convergence applied; nan where none).

    The std convention (docs/drive_format.md): ``h_std_m`` is the horizontal 1-sigma, hypot of the two axes,
    so an axis without its own std gets h_std / sqrt(2); ``std_east_m`` / ``std_north_m`` are used where the
    receiver gives them (RTKLIB sde/sdn, UBX, GST). Fixes of a type not in ``gnss.position_fixes`` or not
    finite are left out; every std is floored at ``gnss.min_std_m`` (receivers under-report)."""
    g = params.gnss
    t = np.array([f.t_s for f in positions], dtype=float)
    east = np.array([f.east_m for f in positions], dtype=float)
    north = np.array([f.north_m for f in positions], dtype=float)
    fix = np.array([int(f.fix) for f in positions], dtype=int)
    h = np.array([f.h_std_m for f in gnss_fixes], dtype=float)
    se = np.array([f.std_east_m for f in gnss_fixes], dtype=float)
    sn = np.array([f.std_north_m for f in gnss_fixes], dtype=float)
    reported = (np.isfinite(h) & (h > 0)) | (np.isfinite(se) & (se > 0))  # before the defaults fill them in
    default_axis = np.array([g.default_std_m(k) for k in fix], dtype=float) / SQRT2
    per_axis = np.where(np.isfinite(h) & (h > 0), h / SQRT2, default_axis)
    se = np.where(np.isfinite(se) & (se > 0), se, per_axis)
    sn = np.where(np.isfinite(sn) & (sn > 0), sn, per_axis)
    keep = np.isin(fix, list(g.position_fixes)) & np.isfinite(east) & np.isfinite(north) & np.isfinite(t)
    refused = np.zeros(len(t), dtype=bool)
    if verdicts:
        v = np.asarray(verdicts, dtype=float).reshape(len(verdicts), -1)[:, :2]  # (t_s, refused, inflation)
        bad = np.sort(v[v[:, 1] > 0.5, 0])
        if len(bad):
            i = np.clip(np.searchsorted(bad, t), 0, len(bad) - 1)
            refused = bad[i] == t
    arr = FixArrays(t_s=t, east_m=east, north_m=north, fix=fix, std_east_m=np.maximum(se, g.min_std_m),
                    std_north_m=np.maximum(sn, g.min_std_m), std_reported=reported, refused=refused,
                    course_yaw_rad=(np.asarray(course_yaw_rad, dtype=float) if course_yaw_rad is not None
                                    else np.full(len(t), np.nan)),
                    speed_mps=np.array([f.speed_mps for f in gnss_fixes], dtype=float))
    return arr.take(keep)

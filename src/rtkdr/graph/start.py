"""Where the causal graph starts: the dead reckoning so far laid onto the fixes so far (weighted Procrustes).

No GPS heading is needed (3.3's heading from consecutive fixes needs fixes metres apart, so 16 m single-point
fixes never give one): the DR path's shape against the fixes' cloud fixes the rotation once the path is long
against their scatter. The rotation's 1-sigma is that of a weighted 2D Procrustes fit,

    sigma_phi^2 = kappa^2 / sum_i |a_i|^2 / sigma_i^2

(a_i the DR antenna positions about their weighted centroid, sigma_i the fixes' per-axis 1-sigma, kappa^2 the
fit's a-posteriori variance factor, at least 1: receivers under-report). The graph starts once it is within
``graph.start_heading_std_deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.graph.initial import rigid_fit

MIN_START_FIXES = 3


@dataclass(frozen=True)
class StartPose:
    """The pose at the newest DR step (east_m, north_m, yaw_rad, grid frame) and its 1-sigma (east_m, north_m,
    yaw_rad); fixes_used: how many fixes the fit had."""

    pose: tuple[float, float, float]
    sigmas: tuple[float, float, float]
    fixes_used: int


def start_pose(dr_antenna: np.ndarray, fix_en: np.ndarray, fix_std_m: np.ndarray, dr_now: tuple[float, float, float],
               max_heading_std_rad: float) -> StartPose | None:
    """dr_antenna (F, 2): the DR antenna position (DR frame) at each fix's time; fix_en (F, 2) the fixes,
    fix_std_m (F,) their per-axis 1-sigma; dr_now: the DR reference-point pose now (DR frame). None while the
    heading is not yet determined to max_heading_std_rad."""
    if len(fix_en) < MIN_START_FIXES:
        return None
    w = 1.0 / np.square(fix_std_m)
    phi, t = rigid_fit(dr_antenna, fix_en, w)
    c, s = math.cos(phi), math.sin(phi)
    rot = np.array([[c, -s], [s, c]])
    resid = dr_antenna @ rot.T + t - fix_en
    dof = max(2 * len(fix_en) - 3, 1)
    kappa2 = max(1.0, float(np.sum(w[:, None] * resid ** 2)) / dof)
    centred = dr_antenna - (w @ dr_antenna) / w.sum()
    info = float(np.sum(w * np.sum(centred ** 2, axis=1)))
    if info <= 0.0:
        return None
    sigma_phi = math.sqrt(kappa2 / info)
    if sigma_phi > max_heading_std_rad:
        return None
    e0, n0, y0 = dr_now
    ref = rot @ np.array([e0, n0]) + t
    # the position's 1-sigma: the centroid's plus the rotation's lever from the centroid to now
    centroid = (w @ dr_antenna) / w.sum()
    arm = math.hypot(e0 - centroid[0], n0 - centroid[1])
    sigma_pos = math.hypot(math.sqrt(kappa2 / w.sum()), arm * sigma_phi)
    return StartPose(pose=(float(ref[0]), float(ref[1]), y0 + phi), sigmas=(sigma_pos, sigma_pos, sigma_phi),
                     fixes_used=len(fix_en))

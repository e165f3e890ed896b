"""A starting point for the graph: dead reckoning laid onto the fixes piece by piece.

Robust kernels from a cold start fail (a wrong start makes good fixes look like outliers), and Gauss-Newton
wants headings within tens of degrees. Each window of the drive (at least ``MIN_WINDOW_S`` and a DR path of at
least ``MIN_PATH_M`` or ten fix std's, so the rotation is determined) gets the rigid transform that best puts
its DR positions on its fixes (weighted Procrustes); windows without enough fixes (a tunnel) take a neighbour's.
"""

from __future__ import annotations

import math

import numpy as np

from rtkdr.core.angles import wrap_pi

MIN_WINDOW_S = 20.0
MIN_PATH_M = 50.0


def rigid_fit(src: np.ndarray, dst: np.ndarray, w: np.ndarray) -> tuple[float, np.ndarray]:
    """Rotation angle [rad] and translation (2,) minimising sum w |R src + t - dst|^2 (2D Procrustes)."""
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    a, b = src - cs, dst - cd
    num = np.sum(w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    den = np.sum(w * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    phi = math.atan2(num, den)
    c, s = math.cos(phi), math.sin(phi)
    t = cd - np.array([c * cs[0] - s * cs[1], s * cs[0] + c * cs[1]])
    return phi, t


def initial_poses(node_t_s: np.ndarray, node_dr: np.ndarray, node_path_m: np.ndarray, fix_node: np.ndarray,
                  fix_en: np.ndarray, fix_std_m: np.ndarray) -> np.ndarray:
    """(N, 3) start poses: node_dr (N, 3) the DR poses (DR frame), node_path_m (N,) distance driven to each node,
    fix_node (F,) node index of each fix, fix_en (F, 2) antenna positions, fix_std_m (F,) their 1-sigma."""
    n = len(node_t_s)
    if len(fix_node) == 0:
        return node_dr.copy()
    order = np.argsort(fix_node, kind="stable")
    fn, fe, fs = fix_node[order], fix_en[order], fix_std_m[order]
    need_path = max(MIN_PATH_M, 10.0 * float(np.median(fs)))
    # windows over the fixes: [i0, i1) grown until long enough in time and path
    windows = []
    i0 = 0
    while i0 < len(fn):
        i1 = i0 + 1
        while i1 < len(fn) and not (node_t_s[fn[i1 - 1]] - node_t_s[fn[i0]] >= MIN_WINDOW_S
                                    and node_path_m[fn[i1 - 1]] - node_path_m[fn[i0]] >= need_path):
            i1 += 1
        windows.append((i0, i1))
        i0 = i1
    if len(windows) > 1:  # a short last window joins the one before (its rotation would be noise)
        a0, _ = windows[-2]
        _, b1 = windows[-1]
        if node_path_m[fn[b1 - 1]] - node_path_m[fn[windows[-1][0]]] < need_path:
            windows[-2:] = [(a0, b1)]
    transforms = []
    for i0, i1 in windows:
        src = node_dr[fn[i0:i1], :2]
        w = 1.0 / fs[i0:i1] ** 2
        spread = node_path_m[fn[i1 - 1]] - node_path_m[fn[i0]]
        if i1 - i0 >= 3 and spread >= 0.5 * need_path:
            phi, t = rigid_fit(src, fe[i0:i1], w)
        else:  # too short to turn: translate only, keep the previous rotation
            phi = transforms[-1][1] if transforms else 0.0
            c, s = math.cos(phi), math.sin(phi)
            rot = src @ np.array([[c, s], [-s, c]])
            t = (w @ (fe[i0:i1] - rot)) / w.sum()
        transforms.append((node_t_s[fn[i0]], phi, t))
    # each node takes the transform of the window it falls in (before the first: the first)
    starts = np.array([tr[0] for tr in transforms])
    which = np.clip(np.searchsorted(starts, node_t_s, side="right") - 1, 0, len(transforms) - 1)
    out = np.empty((n, 3))
    for k, (_, phi, t) in enumerate(transforms):
        m = which == k
        c, s = math.cos(phi), math.sin(phi)
        x, y = node_dr[m, 0], node_dr[m, 1]
        out[m, 0] = c * x - s * y + t[0]
        out[m, 1] = s * x + c * y + t[1]
        out[m, 2] = node_dr[m, 2] + phi
    out[:, 2] = wrap_pi(out[:, 2])
    return out

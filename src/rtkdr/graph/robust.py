"""The robust scheme for the fixes (beyond the paper; docs/algorithm.md "Factor graph, robust scheme").

Two steps, each on the whitened residuals of a solution:

1. The receiver's std is checked against what its fixes do (a posteriori variance factor, as geodesy adjusts
   observation groups): per window of ``graph.variance_window_s``, the robust spread (1.4826 x the median
   absolute whitened residual, per axis) scales the window's std up, never down for a reported std
   (receivers under-report in canyons; a spread that is smaller may be luck), down to
   sqrt(``ekf.min_inflation_default_std``) for an assumed one; at most ``graph.max_std_factor`` for code
   fixes, ``graph.max_std_factor_rtk`` for carrier (RTK) fixes.
2. The Geman-McClure kernel, graduated (Yang et al., "Graduated Non-Convexity for Robust Spatial Perception",
   2020): the weights w = (mu c^2 / (r^2 + mu c^2))^2, mu halving each stage down to 1 over
   ``graph.robust_stages`` stages, c = ``graph.robust_k`` sigmas. Not from a convex start: a majority of lying
   fixes in a canyon is self-consistent, and a convex start follows the majority. The start is the front end's
   solution instead (the causal run's verdicts, 3.3), which knew the car's past when the lie began.
"""

from __future__ import annotations

import numpy as np

MAD_TO_SIGMA = 1.4826  # a Gaussian's sigma per median absolute deviation
MU_STEP = 2.0


def variance_factors(t_s: np.ndarray, whitened: np.ndarray, window_s: float, reported: np.ndarray,
                     max_std_factor: np.ndarray | float, min_default_variance_factor: float) -> np.ndarray:
    """(F,) std scale per fix from the robust spread of its window's whitened residuals (F, 2); at most
    max_std_factor (per fix or one for all)."""
    k = np.zeros(len(t_s))
    if not len(t_s):
        return k
    win = np.floor((t_s - t_s[0]) / window_s).astype(int)
    spread = np.ones(win.max() + 1)
    for w in np.unique(win):
        r = np.abs(whitened[win == w]).ravel()
        if len(r) >= 6:  # three fixes at least: a spread of fewer is noise
            spread[w] = MAD_TO_SIGMA * np.median(r)
    k = spread[win]
    lo = np.where(reported, 1.0, np.sqrt(min_default_variance_factor))
    return np.clip(k, lo, max_std_factor)


def gnc_schedule(stages: int) -> list[float]:
    """The mu of each stage: MU_STEP^(stages-1) down to 1 (the start is the front end's solution, not a cold
    one, so the kernel need not start convex)."""
    return [MU_STEP ** k for k in range(stages - 1, -1, -1)]


def gm_weights(whitened_norm: np.ndarray, c: float, mu: float) -> np.ndarray:
    """Geman-McClure GNC weights in [0, 1]."""
    m = mu * c * c
    return (m / (whitened_norm ** 2 + m)) ** 2


def conflict_m(t_s: np.ndarray, residual_m: np.ndarray, weight: np.ndarray, window_s: float) -> np.ndarray:
    """(F,) per fix, the disagreement of its window's fixes with the solution [m]: the RMS over the window of
    (1 - w) x the residual distance. A window whose fixes fall in two self-consistent groups (lies that are a
    local majority) is ambiguous, and the solution's std must cover the gap: the marginal covariance, which
    believes the weights, cannot."""
    if not len(t_s):
        return np.zeros(0)
    win = np.floor((t_s - t_s[0]) / window_s).astype(int)
    n = np.bincount(win)
    sq = np.bincount(win, weights=(1.0 - weight) * residual_m ** 2, minlength=len(n))
    return np.sqrt(sq / np.maximum(n, 1))[win]


def bias_rms_m(t_s: np.ndarray, bias_m: np.ndarray, window_s: np.ndarray) -> np.ndarray:
    """(G,) per GNSS bias node, the RMS per axis of the estimated biases (G, 2) [m] within +/- half its window
    [s] (the bias time constant): what the receiver's slow error was on this drive."""
    sq = np.mean(bias_m ** 2, axis=1)
    csum = np.concatenate([[0.0], np.cumsum(sq)])
    lo = np.searchsorted(t_s, t_s - 0.5 * window_s, side="left")
    hi = np.searchsorted(t_s, t_s + 0.5 * window_s, side="right")
    return np.sqrt((csum[hi] - csum[lo]) / np.maximum(hi - lo, 1))

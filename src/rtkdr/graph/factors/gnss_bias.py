"""GNSS error bias: a first-order Gauss-Markov process between two bias nodes (the receiver's slow error).

Metre-level receivers' errors are biased to one side for tens of seconds to minutes (ionosphere and
troposphere residuals, multipath in a street); modelled as g_j = phi g_i + w with phi = exp(-dt / tau) and
var(w) = sigma^2 (1 - phi^2), so the stationary spread of g is sigma (docs/algorithm.md "Noise models").
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np


def gauss_markov_residual(g_i: np.ndarray, g_j: np.ndarray, phi: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """Residual g_j - phi g_i (2,) [m]; Jacobians w.r.t. g_i, g_j (2x2 each)."""
    return np.asarray(g_j) - phi * np.asarray(g_i), [-phi * np.eye(2), np.eye(2)]


def _error(phi, this, values, jacobians):
    keys = this.keys()
    r, (h_i, h_j) = gauss_markov_residual(values.atVector(keys[0]), values.atVector(keys[1]), phi)
    if jacobians is not None:
        jacobians[0] = h_i
        jacobians[1] = h_j
    return r


def gauss_markov_factor(gtsam, key_i: int, key_j: int, dt_s: float, tau_s: float, sigma_m: float):
    """The GTSAM factor between two bias nodes dt_s apart: time constant tau_s [s], stationary 1-sigma sigma_m."""
    phi = math.exp(-dt_s / tau_s)
    noise = gtsam.noiseModel.Isotropic.Sigma(2, max(sigma_m * math.sqrt(1.0 - phi * phi), 1e-6))
    return gtsam.CustomFactor(noise, [key_i, key_j], partial(_error, phi))

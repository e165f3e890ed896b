"""A Rauch-Tung-Striebel smoother over the Kalman fusion's forward pass (offline: ``rtkdr run --smooth``).

Beyond the paper (docs/algorithm.md "Smoother"): post-processing suites reach
their accuracy by running the filter forward, then backward over what it
stored; a tunnel's drift then closes from both ends. The forward pass
(:class:`rtkdr.core.ekf_fusion.EkfFusion` with a :class:`SmootherRecord`)
stores per output step, after initialisation:

- the step's transition (the DR displacement east/north [m], the turning time [s] and the GNSS bias decay of
  :func:`rtkdr.core.ekf.predict`),
- the covariance the next step's prediction starts from (its upper triangle: 36 floats),
- the nominal state after the step (position incl. the correction still to blend in, east_m/north_m, and yaw_rad),
- at steps with a measurement (or whose covariance changed before the next prediction: the monitor's
  growth, a standstill cap) only: the covariance after the step's prediction and the nominal jump (8 floats).

That is 8 x (1 + 4 + 36 + 3 + 1) = 360 bytes per step, plus 8 x 72 = 576 bytes per update: at 50 Hz speed
steps and 10 Hz fixes, about 85 MB per hour of drive (numpy arrays, grown in chunks). The backward pass
works on the error state relative to the forward estimate:

    e_k = C_k (e_{k+1} + d_{k+1}),   C_k = P_k|k F_{k+1}^T P_{k+1|k}^-1
    P^s_k = P_k|k + C_k (P^s_{k+1} - P_{k+1|k}) C_k^T

with d the nominal jump of an update (x_{k+1|k+1} - x_{k+1|k}). Non-Kalman changes of the covariance
(the position floor, a re-anchor, a confidence reset, the monitor's growth) count as process noise of
their step. States whose variance is 0 throughout (frozen by ``*.enabled = false``, the bias of RTK-fixed-only
drives) are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.core import ekf

N = ekf.N_STATES
N_UPPER = N * (N + 1) // 2
N_TRANSITION = 4  # d_east_m, d_north_m, dt_turn_s, bias decay
CHUNK = 65536  # rows allocated at a time
_IU = np.triu_indices(N)
_DIAG = [k for k, (i, j) in enumerate(zip(*_IU)) if i == j]  # the diagonal's places in an upper triangle


def _upper(p: list[list[float]]) -> list[float]:
    return [p[i][j] for i in range(N) for j in range(i, N)]


def _full(upper: np.ndarray) -> np.ndarray:
    """(n, N_UPPER) upper triangles -> (n, N, N) symmetric matrices."""
    out = np.zeros((upper.shape[0], N, N))
    out[:, _IU[0], _IU[1]] = upper
    out[:, _IU[1], _IU[0]] = upper
    return out


def transition(d_east_m: np.ndarray, d_north_m: np.ndarray, dt_turn_s: np.ndarray, bias_decay: np.ndarray) -> np.ndarray:
    """The (n, N, N) Jacobians F of :func:`rtkdr.core.ekf.predict` (identity plus its five terms and the bias decay)."""
    f = np.broadcast_to(np.eye(N), (len(d_east_m), N, N)).copy()
    f[:, ekf.E, ekf.YAW] = -d_north_m
    f[:, ekf.N, ekf.YAW] = d_east_m
    f[:, ekf.E, ekf.SCALE] = d_east_m
    f[:, ekf.N, ekf.SCALE] = d_north_m
    f[:, ekf.YAW, ekf.OFFSET] = -dt_turn_s
    f[:, ekf.BIAS_E, ekf.BIAS_E] = bias_decay
    f[:, ekf.BIAS_N, ekf.BIAS_N] = bias_decay
    return f


class SmootherRecord:
    """The forward pass's store (see the module docstring); one row per output step after initialisation."""

    def __init__(self) -> None:
        self.n = 0
        self._t = np.empty(0)
        self._f = np.empty((0, N_TRANSITION))
        self._p = np.empty((0, N_UPPER))
        self._x = np.empty((0, 3))
        self._floor = np.empty(0)
        self.updates: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # row -> (prior upper triangle, nominal jump)
        self._pending: tuple | None = None

    def _grow(self) -> None:
        size = self._t.shape[0] + CHUNK
        self._t = np.resize(self._t, size)
        self._f = np.resize(self._f, (size, N_TRANSITION))
        self._p = np.resize(self._p, (size, N_UPPER))
        self._x = np.resize(self._x, (size, 3))
        self._floor = np.resize(self._floor, size)

    def predicted(self, d_east_m: float, d_north_m: float, dt_turn_s: float, bias_decay: float, p_before: list[list[float]],
                  p_after: list[list[float]], x: tuple[float, ...], n_updates: int) -> None:
        """At the step's predict: its transition, the covariance it propagated (which becomes the previous row's:
        what the monitor's growth or a standstill cap did since that row belongs to it) and the predicted
        covariance and nominal (N states)."""
        k = self.n - 1
        if k >= 0:
            upper = _upper(p_before)
            if k not in self.updates and not np.array_equal(self._p[k], upper):
                # changed since that row's predict (the monitor's growth, a standstill cap): its own prediction is
                # what the row stored, kept as its prior
                self.updates[k] = (_full(self._p[k:k + 1])[0], np.zeros(N))
            self._p[k] = upper
        self._pending = (d_east_m, d_north_m, dt_turn_s, bias_decay, p_after, x, n_updates)

    def step(self, t_s: float, p: list[list[float]], x: tuple[float, ...], n_updates: int, floor_m: float) -> None:
        """The end of an output step: the covariance and nominal (N states) after everything the step did, and the
        forward h_std's honesty floor (the recent disagreement of self-consistent fixes) [m]."""
        if self.n == self._t.shape[0]:
            self._grow()
        k = self.n
        pending, self._pending = self._pending, None
        if pending is None:  # the first step (initialisation: no predict before it) or a step without predict
            f = (0.0, 0.0, 0.0, 1.0)
            changed = False
        else:
            f = pending[:N_TRANSITION]
            changed = n_updates != pending[6]
            if changed:
                self.updates[k] = (np.array(pending[4]), np.subtract(x, pending[5]))
        self._t[k] = t_s
        self._f[k] = f
        self._p[k] = _upper(p)
        self._x[k] = (x[0], x[1], x[2])
        self._floor[k] = floor_m
        self.n = k + 1

    @property
    def nbytes(self) -> int:
        """Memory held [bytes]."""
        rows = self._t.nbytes + self._f.nbytes + self._p.nbytes + self._x.nbytes + self._floor.nbytes
        return rows + sum(a.nbytes + b.nbytes for a, b in self.updates.values())


@dataclass(frozen=True)
class Smoothed:
    """The smoothed states at the recorded steps: arrays of shape (n,), plane frame, SI."""

    t_s: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    yaw_rad: np.ndarray
    h_std_m: np.ndarray  # DRMS of the smoothed position covariance, at least the forward pass's honesty floor
    heading_std_rad: np.ndarray


def smooth(record: SmootherRecord) -> Smoothed:
    """The backward pass (see the module docstring), in chunks of CHUNK steps (memory: ~2 kB per chunk row)."""
    n = record.n
    t, f_par, x = record._t[:n], record._f[:n], record._x[:n]
    if n == 0:
        empty = np.zeros(0)
        return Smoothed(empty, empty, empty, empty, empty, empty)
    active = np.flatnonzero((record._p[:n][:, _DIAG] > 0.0).any(axis=0))
    ix = np.ix_(active, active)
    m = len(active)

    def matrices(a: int, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Rows a..b-1: F, the covariance after the step, before its update, and the nominal jump (active states)."""
        post = _full(record._p[a:b])[:, active][:, :, active]
        F = transition(f_par[a:b, 0], f_par[a:b, 1], f_par[a:b, 2], f_par[a:b, 3])[:, active][:, :, active]
        prior = post.copy()  # without a measurement the step's covariance is its prediction
        jump = np.zeros((b - a, m))
        for k in range(a, b):
            upd = record.updates.get(k)
            if upd is not None:
                prior[k - a] = upd[0][ix]
                jump[k - a] = upd[1][active]
        return F, post, prior, jump

    err = np.zeros((n, N))
    var = np.zeros((n, N))
    _, post_last, _, _ = matrices(n - 1, n)
    var[n - 1, active] = np.diagonal(post_last[0])
    e_next = np.zeros(m)
    ps_next = post_last[0]
    hi = n - 1  # rows [lo, hi) are smoothed from row hi
    while hi > 0:
        lo = max(0, hi - CHUNK)
        F, post, prior, jump = matrices(lo, hi + 1)
        # C_k = P_k F_{k+1}^T prior_{k+1}^-1 for the chunk at once (prior symmetric: solve prior X = F P, C = X^T)
        gain = np.transpose(np.linalg.solve(_regular(prior[1:]), F[1:] @ post[:-1]), (0, 2, 1))
        for k in range(hi - 1, lo - 1, -1):
            i = k - lo
            c = gain[i]
            e_next = c @ (e_next + jump[i + 1])
            ps_next = post[i] + c @ (ps_next - prior[i + 1]) @ c.T
            err[k, active] = e_next
            var[k, active] = np.diagonal(ps_next)
        hi = lo
    var = np.maximum(var, 0.0)
    yaw = x[:, 2] + err[:, ekf.YAW]
    return Smoothed(
        t_s=t.copy(),
        east_m=x[:, 0] + err[:, ekf.E],
        north_m=x[:, 1] + err[:, ekf.N],
        yaw_rad=(yaw + math.pi) % (2.0 * math.pi) - math.pi,
        h_std_m=np.maximum(np.sqrt(var[:, ekf.E] + var[:, ekf.N]), record._floor[:n]),
        heading_std_rad=np.sqrt(var[:, ekf.YAW]),
    )


def _regular(p: np.ndarray) -> np.ndarray:
    """A tiny diagonal loading (relative to each state's own scale) so a near-singular prediction solves; a state
    with no variance at that step (the GNSS bias while fixes are RTK fixed) gets 1e-30 (its rows of P are 0, so
    its gain is 0)."""
    scale = np.maximum(np.abs(np.diagonal(p, axis1=1, axis2=2)), 1e-18)
    return p + np.eye(p.shape[1]) * (1e-12 * scale)[:, :, None]


def apply(steps: list, smoothed: Smoothed) -> list:
    """The forward StepOutputs with the smoothed pose, h_std and heading std in their last ``len(smoothed.t_s)``
    rows (those since initialisation; no correction is pending in a smoothed estimate: correction_m = 0)."""
    n = len(smoothed.t_s)
    k = len(steps) - n
    if k < 0 or (n and steps[k].t_s != smoothed.t_s[0]):
        raise ValueError("the smoothed rows do not line up with the steps (was the engine built with smoother=True?)")
    out = steps[:k]
    for s, e, no, y, h, hs in zip(steps[k:], smoothed.east_m.tolist(), smoothed.north_m.tolist(), smoothed.yaw_rad.tolist(),
                                  smoothed.h_std_m.tolist(), smoothed.heading_std_rad.tolist()):
        out.append(s._replace(east_m=e, north_m=no, yaw_rad=y, h_std_m=h, heading_std_rad=hs, correction_m=0.0))
    return out

"""Covariance of the fused pose: a small error-state Kalman filter beside the paper's blend (3.5).

The engine keeps the nominal state (fused east/north/yaw, the yaw-rate offset and
wheel scale of the calibrations, the GNSS latency); this module keeps the 6 x 6
covariance of its errors and turns a GNSS position into a correction of each:

    index  error state            unit
    0, 1   east, north            m
    2      yaw                    rad
    3      yaw-rate offset        rad/s   (yaw rate = raw - offset)
    4      wheel scale            1       (distance = raw x scale)
    5      GNSS latency           s       (a fix stamped t is valid at t - latency)
    6, 7   GNSS bias east, north  m       (fix = position + bias + white noise; first-order Gauss-Markov)

The bias states carry the part of a receiver's error that stays on one side for
tens of seconds (multipath, a canyon's reflections, DGPS/SBAS corrections ageing):
treating it as white noise lets every fix pull the heading through the
position-yaw correlation, and DR then drifts between fixes by more than the fixes err.

The latency is measured by the clock-offset regression of speeds (``EkfFusion.latency_measurement``), not
by positions: at a steady speed a late clock and a position offset look the same in positions.

Why beyond the paper (docs/algorithm.md, "Fusion"): the paper replaces the DR
error by the receiver's std when a fix is applied and moves the output all the
way to it. With metre-level fixes (DGPS, single point, 1 Hz) that passes the
receiver's noise straight through and gives no way to learn a large yaw-rate
offset fast; weighting each fix by the two errors, and letting the position
innovation correct heading, offset and scale through their correlations, is what the open estimators (KF-GINS, robot_localization) do.

Everything here is plain Python on lists (the predict runs at every speed
step, where numpy's call overhead costs more than the arithmetic), sparse in
the Jacobian's known structure. A list element is updated as ``x[i] = x[i] + y``,
never ``x[i] += y``: compiled (rtkdr.compiled), the augmented form goes through
Python's generic number protocol, the plain one is C double arithmetic (the same
IEEE result either way).
"""

from __future__ import annotations

import math
from typing import Final

N_STATES: Final = 8
# the error state's indices (Final: mypyc inlines them, rtkdr.compiled)
E: Final = 0
N: Final = 1
YAW: Final = 2
OFFSET: Final = 3
SCALE: Final = 4
LATENCY: Final = 5
BIAS_E: Final = 6
BIAS_N: Final = 7


def zeros() -> list[list[float]]:
    return [[0.0] * N_STATES for _ in range(N_STATES)]


def diagonal(values: tuple[float, ...]) -> list[list[float]]:
    """A covariance with the given variances (units of each state squared)."""
    p = zeros()
    for i, v in enumerate(values):
        p[i][i] = v
    return p


def predict(p: list[list[float]], d_east_m: float, d_north_m: float, dt_s: float, q_pos_m2: float, q_yaw_rad2: float,
            q_offset: float, q_scale: float, q_latency: float, bias_decay: float = 1.0, q_bias_m2: float = 0.0) -> None:
    """Propagate the covariance over one DR step (3.2), in place.

    d_east_m, d_north_m: the step's displacement in the plane; dt_s: its turning duration.
    Linearised motion: east += d cos(yaw), north += d sin(yaw), yaw += (raw - offset) dt,
    d = raw distance x scale, bias *= bias_decay (exp(-step / tau)), so F = I except
    F[e][yaw] = -d_north, F[n][yaw] = d_east, F[e][scale] = d_east, F[n][scale] = d_north, F[yaw][offset] = -dt,
    F[b][b] = bias_decay.
    q_*: process noise added to each diagonal element (variances); q_bias_m2 to each bias variance.
    """
    a = -d_north_m
    b = d_east_m
    c = -dt_s
    p0, p1, p2, p3, p4 = p[0], p[1], p[2], p[3], p[4]
    # P' = (F P) F^T. Rows 0-2 of F P change, and F^T then changes columns 0-2 of every row. Rows 0-2 are
    # built whole from their values (their new lists, unboxed until then); rows 3-7 have columns 0-2 rewritten.
    r0 = _turned_row(p0, p2, a, p4, b, a, b, c, d_north_m)
    r1 = _turned_row(p1, p2, b, p4, d_north_m, a, b, c, d_north_m)
    r2 = _turned_yaw_row(p2, p3, c, a, b, d_north_m)
    for i in range(3, N_STATES):
        r = p[i]
        x2, x3, x4 = r[2], r[3], r[4]
        r[0] = r[0] + a * x2 + b * x4
        r[1] = r[1] + b * x2 + d_north_m * x4
        r[2] = x2 + c * x3
    p[0], p[1], p[2] = r0, r1, r2
    p[0][0] = p[0][0] + q_pos_m2
    p[1][1] = p[1][1] + q_pos_m2
    p[2][2] = p[2][2] + q_yaw_rad2
    p[3][3] = p[3][3] + q_offset
    p[4][4] = p[4][4] + q_scale
    p[5][5] = p[5][5] + q_latency
    if bias_decay != 1.0:
        for i in range(BIAS_E):
            row = p[i]
            row[BIAS_E] = row[BIAS_E] * bias_decay
            row[BIAS_N] = row[BIAS_N] * bias_decay
        d2 = bias_decay * bias_decay
        for i in range(BIAS_E, BIAS_N + 1):
            row = p[i]
            for j in range(BIAS_E):
                row[j] = row[j] * bias_decay
            row[BIAS_E] = row[BIAS_E] * d2
            row[BIAS_N] = row[BIAS_N] * d2
    p[BIAS_E][BIAS_E] = p[BIAS_E][BIAS_E] + q_bias_m2
    p[BIAS_N][BIAS_N] = p[BIAS_N][BIAS_N] + q_bias_m2
    # P was symmetric, and apart from rows/columns 0-2 every change above is made to both halves alike: only
    # the pairs with an index in 0-2 can differ (tests/test_ekf_predict.py: bit for bit the full form)
    _symmetrise(p, 3)


def _turned_row(base: list[float], u: list[float], ku: float, w: list[float], kw: float,
                a: float, b: float, c: float, d: float) -> list[float]:
    """Row 0 or 1 of F P F^T: the row of F P, ``base + ku u + kw w``, with its columns 0-2 then turned by F^T
    (``x0 + a x2 + b x4``, ``x1 + b x2 + d x4``, ``x2 + c x3``); the arithmetic of the loop it replaces."""
    x0 = base[0] + ku * u[0] + kw * w[0]
    x1 = base[1] + ku * u[1] + kw * w[1]
    x2 = base[2] + ku * u[2] + kw * w[2]
    x3 = base[3] + ku * u[3] + kw * w[3]
    x4 = base[4] + ku * u[4] + kw * w[4]
    x5 = base[5] + ku * u[5] + kw * w[5]
    x6 = base[6] + ku * u[6] + kw * w[6]
    x7 = base[7] + ku * u[7] + kw * w[7]
    return [x0 + a * x2 + b * x4, x1 + b * x2 + d * x4, x2 + c * x3, x3, x4, x5, x6, x7]


def _turned_yaw_row(p2: list[float], p3: list[float], c: float, a: float, b: float, d: float) -> list[float]:
    """Row 2 (yaw) of F P F^T: ``p2 + c p3``, its columns 0-2 then turned by F^T as in :func:`_turned_row`."""
    x0 = p2[0] + c * p3[0]
    x1 = p2[1] + c * p3[1]
    x2 = p2[2] + c * p3[2]
    x3 = p2[3] + c * p3[3]
    x4 = p2[4] + c * p3[4]
    x5 = p2[5] + c * p3[5]
    x6 = p2[6] + c * p3[6]
    x7 = p2[7] + c * p3[7]
    return [x0 + a * x2 + b * x4, x1 + b * x2 + d * x4, x2 + c * x3, x3, x4, x5, x6, x7]


def _symmetrise(p: list[list[float]], rows: int = N_STATES) -> None:
    """Each pair (i, j), i < rows, made equal to its mean where the two halves differ."""
    for i in range(rows):
        row = p[i]
        for j in range(i + 1, N_STATES):
            a, b = row[j], p[j][i]
            if a != b:  # most pairs already are (the untouched blocks): their mean is the same value, not rewritten
                m = 0.5 * (a + b)
                row[j] = m
                p[j][i] = m


def position_h(j_yaw_east: float, j_yaw_north: float) -> tuple[list[float], list[float]]:
    """The two measurement rows of a GNSS position (antenna already moved to the reference point).

    The fix is compared at its time of validity: predicted = fused now - (odometry since then, rotated) + bias,
    so the yaw error enters through the rotated displacement (j_yaw_*). The latency column is 0 (see the
    module docstring).
    """
    he = [1.0, 0.0, j_yaw_east, 0.0, 0.0, 0.0, 1.0, 0.0]
    hn = [0.0, 1.0, j_yaw_north, 0.0, 0.0, 0.0, 0.0, 1.0]
    return he, hn


def _dot(a: list[float], b: list[float]) -> float:
    """sum(a[i] * b[i]) over the states, added in index order from 0.0: the builtin sum's additions (Python
    3.11), as C doubles when compiled (mypyc ran the builtin over boxed floats)."""
    acc = 0.0
    for i in range(N_STATES):
        acc = acc + a[i] * b[i]
    return acc


def _times(p: list[list[float]], h: list[float]) -> list[float]:
    """P h: shape (N_STATES,)."""
    return [_dot(row, h) for row in p]


def variance_along(p: list[list[float]], h: list[float]) -> float:
    """h P h^T: the variance the state gives a scalar measurement with row h (its innovation variance less R)."""
    return _dot(h, _times(p, h))


def mahalanobis2(p: list[list[float]], he: list[float], hn: list[float], r_m2: float, innov_e: float, innov_n: float) -> float:
    """Squared Mahalanobis distance of a 2D innovation: nu^T (H P H^T + R)^-1 nu (chi-square, 2 dof)."""
    phe = _times(p, he)
    phn = _times(p, hn)
    s_ee = _dot(he, phe) + r_m2
    s_nn = _dot(hn, phn) + r_m2
    s_en = _dot(he, phn)
    det = s_ee * s_nn - s_en * s_en
    if not det > 0.0:
        return math.inf
    return (s_nn * innov_e * innov_e - 2.0 * s_en * innov_e * innov_n + s_ee * innov_n * innov_n) / det


def scalar_update(p: list[list[float]], h: list[float], r: float, innov: float, dx: list[float]) -> None:
    """One scalar measurement (z - h x = innov, variance r): accumulates the correction in dx, updates p in place.

    Joseph-free form P - K H P; two sequential scalar updates equal one 2D update when R is diagonal.
    The innovation is reduced by what the earlier updates in dx already explain (sequential form).
    """
    ph = _times(p, h)
    s = _dot(h, ph) + r
    if not s > 0.0:
        return
    resid = innov - _dot(h, dx)
    k = [x / s for x in ph]
    for i in range(N_STATES):
        dx[i] = dx[i] + k[i] * resid
        ki = k[i]
        row = p[i]
        for j in range(N_STATES):
            row[j] = row[j] - ki * ph[j]
    _symmetrise(p)
    for i in range(N_STATES):
        if p[i][i] < 0.0:
            p[i][i] = 0.0


def position_std_m(p: list[list[float]]) -> float:
    """Horizontal 1-sigma (DRMS: sqrt of the east and north variances' sum) [m]."""
    return math.sqrt(max(p[0][0] + p[1][1], 0.0))


def inflate_position(p: list[list[float]], var_m2: float) -> None:
    """Add var_m2 to both position variances (a re-anchor: the pose is less certain than the filter thought)."""
    p[0][0] = p[0][0] + var_m2
    p[1][1] = p[1][1] + var_m2


def set_variance(p: list[list[float]], i: int, var: float) -> None:
    """Reset state i to an independent variance (its correlations dropped)."""
    for j in range(N_STATES):
        p[i][j] = 0.0
        p[j][i] = 0.0
    p[i][i] = var


def grow_std(p: list[list[float]], i: int, d_sigma: float) -> None:
    """Grow state i's 1-sigma by d_sigma (an error that adds linearly, e.g. a bridged speed), keeping correlations."""
    var = p[i][i]
    sigma = math.sqrt(var) if var > 0.0 else 0.0
    p[i][i] = (sigma + d_sigma) ** 2


def bias_heading_variance(bias_var_m2: float, tau_s: float, span_s: float, span_m: float) -> float:
    """Variance [rad^2] a Gauss-Markov GNSS bias (stationary variance bias_var_m2 per axis [m^2], time constant
    tau_s [s]) gives a heading fitted over span_s [s] and span_m [m]: the bias moves by
    2 bias_var (1 - exp(-span_s / tau)) [m^2] between the fit's ends, sideways over span_m (small angles).
    0 without a bias (variance or time constant 0) or a span."""
    if not (bias_var_m2 > 0.0 and tau_s > 0.0 and span_m > 0.0 and span_s >= 0.0):
        return 0.0
    return 2.0 * bias_var_m2 * (1.0 - math.exp(-span_s / tau_s)) / (span_m * span_m)


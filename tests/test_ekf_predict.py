"""ekf.predict against the loop form it was unrolled from (issue 13): bit for bit, not within a tolerance.

The compiled engine's speed-up rests on predict building rows 0-2 whole and symmetrising only the pairs
that touch them; both are exact only if the arithmetic is the same and P is symmetric on entry, which
every ekf operation keeps (checked here after a random sequence of them).
"""

from __future__ import annotations

import random

import importlib

import pytest

from rtkdr.compiled import CURRENT, status
from rtkdr.core import ekf

N = ekf.N_STATES
# the pure module, and its compiled copy when built (make fast): the one rtkdr run uses
MODULES = ["rtkdr.core.ekf"] + (["rtkdr._compiled.core.ekf"] if status() == CURRENT else [])


def loop_predict(p, d_east_m, d_north_m, dt_s, q_pos_m2, q_yaw_rad2, q_offset, q_scale, q_latency, bias_decay=1.0, q_bias_m2=0.0):
    """The predict of rtkdr 0.1 before the unrolling: F P row by row, then F^T column by column, full symmetrise."""
    a, b, c = -d_north_m, d_east_m, -dt_s
    p0, p1, p2, p3, p4 = p[0], p[1], p[2], p[3], p[4]
    r0 = [p0[j] + a * p2[j] + b * p4[j] for j in range(N)]
    r1 = [p1[j] + b * p2[j] + d_north_m * p4[j] for j in range(N)]
    r2 = [p2[j] + c * p3[j] for j in range(N)]
    rows = [r0, r1, r2, p3, p[4], p[5], p[6], p[7]]
    for r in rows:
        x2, x3, x4 = r[2], r[3], r[4]
        r[0] = r[0] + a * x2 + b * x4
        r[1] = r[1] + b * x2 + d_north_m * x4
        r[2] = x2 + c * x3
    p[0], p[1], p[2] = r0, r1, r2
    for i, q in enumerate((q_pos_m2, q_pos_m2, q_yaw_rad2, q_offset, q_scale, q_latency)):
        p[i][i] = p[i][i] + q
    if bias_decay != 1.0:
        for i in range(ekf.BIAS_E):
            p[i][ekf.BIAS_E] = p[i][ekf.BIAS_E] * bias_decay
            p[i][ekf.BIAS_N] = p[i][ekf.BIAS_N] * bias_decay
        for i in (ekf.BIAS_E, ekf.BIAS_N):
            for j in range(ekf.BIAS_E):
                p[i][j] = p[i][j] * bias_decay
            p[i][ekf.BIAS_E] = p[i][ekf.BIAS_E] * (bias_decay * bias_decay)
            p[i][ekf.BIAS_N] = p[i][ekf.BIAS_N] * (bias_decay * bias_decay)
    p[ekf.BIAS_E][ekf.BIAS_E] = p[ekf.BIAS_E][ekf.BIAS_E] + q_bias_m2
    p[ekf.BIAS_N][ekf.BIAS_N] = p[ekf.BIAS_N][ekf.BIAS_N] + q_bias_m2
    for i in range(N):
        for j in range(i + 1, N):
            if p[i][j] != p[j][i]:
                p[i][j] = p[j][i] = 0.5 * (p[i][j] + p[j][i])


def random_covariance(rng: random.Random) -> list[list[float]]:
    a = [[rng.gauss(0.0, 10.0 ** rng.uniform(-4, 1)) for _ in range(N)] for _ in range(N)]
    p = [[sum(a[i][k] * a[j][k] for k in range(N)) for j in range(N)] for i in range(N)]
    return p


def random_step(rng: random.Random) -> tuple:
    d = rng.uniform(0.0, 3.0)
    yaw = rng.uniform(-3.2, 3.2)
    return (d * rng.choice((1.0, -1.0)) * abs(rng.gauss(1.0, 0.3)), d * rng.gauss(0.0, 1.0), rng.uniform(0.001, 0.2),
            rng.uniform(0, 1e-3), rng.uniform(0, 1e-5), rng.uniform(0, 1e-9), rng.uniform(0, 1e-8), rng.uniform(0, 1e-6),
            rng.choice((1.0, 1.0 - rng.uniform(0, 0.05))), rng.uniform(0, 1e-3) * (yaw > 0))


@pytest.mark.parametrize("module", MODULES)
@pytest.mark.parametrize("seed", range(20))
def test_predict_is_the_loop_form_bit_for_bit_through_a_filter_run(seed, module):
    ekf = importlib.import_module(module)  # noqa: F811 (the module under test)
    rng = random.Random(seed)
    p = random_covariance(rng)
    p = [[0.5 * (p[i][j] + p[j][i]) for j in range(N)] for i in range(N)]
    ref = [row[:] for row in p]
    for k in range(300):
        step = random_step(rng)
        ekf.predict(p, *step)
        loop_predict(ref, *step)
        assert p == ref, (seed, k)
        if k % 10 == 9:  # a fix now and then, and the other operations the fusion applies: P stays symmetric
            he, hn = ekf.position_h(rng.gauss(0, 2), rng.gauss(0, 2))
            for q in (p, ref):
                dx = [0.0] * N
                ekf.scalar_update(q, he, 0.04, 0.3, dx)
                ekf.scalar_update(q, hn, 0.04, -0.2, dx)
                ekf.grow_std(q, ekf.YAW, 1e-4)
                ekf.inflate_position(q, 0.01)
            assert p == ref, (seed, k)
            assert all(p[i][j] == p[j][i] for i in range(N) for j in range(N))

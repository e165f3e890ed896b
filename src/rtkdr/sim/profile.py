"""Speed profile: jerk- and acceleration-limited motion along a path, exact in time.

The motion is a list of *pieces*, each with constant jerk, so distance,
speed and acceleration are exact cubic / quadratic / linear polynomials of
time inside a piece and can be evaluated at any instant (no integration step,
no drift). Distances here are ``sigma_m``, the 3D distance rolled along the
road, and speeds ``v_mps = d sigma / dt >= 0`` (the direction of travel is
the leg's business, see :mod:`rtkdr.sim.trajectory`).

Planning one move (rest -> rest over a distance with a piecewise-constant
speed limit): every limit interval becomes a *plateau*; speed changes
between plateaus are symmetric S-curves (jerk +J, constant acceleration,
jerk -J) lying inside the faster of the two plateaus, so a car is already
slow when a slow stretch (a curve, a tunnel, a roundabout) begins and only
speeds up after it ends. A plateau too short for its transitions is lowered
(bisection) until they fit; this repeats until every plateau is consistent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SPEED_EPS_MPS = 1e-9  # speeds closer than this are the same plateau
LENGTH_EPS_M = 1e-9
BISECTION_STEPS = 60


@dataclass(frozen=True)
class Limits:
    """Driver limits [SI]: acceleration, deceleration (positive), jerk."""

    accel_mps2: float
    decel_mps2: float
    jerk_mps3: float


def transition_phases(v1_mps: float, v2_mps: float, lim: Limits) -> list[tuple[float, float]]:
    """S-curve from ``v1`` to ``v2`` at zero acceleration at both ends.

    Returns ``[(duration_s, jerk_mps3), ...]`` (2 or 3 phases; empty if equal).
    """
    dv = v2_mps - v1_mps
    if abs(dv) < SPEED_EPS_MPS:
        return []
    sign = 1.0 if dv > 0 else -1.0
    a_max = lim.accel_mps2 if dv > 0 else lim.decel_mps2
    j = lim.jerk_mps3
    if abs(dv) >= a_max * a_max / j:
        t_jerk = a_max / j
        t_const = abs(dv) / a_max - t_jerk
    else:
        t_jerk = math.sqrt(abs(dv) / j)
        t_const = 0.0
    phases = [(t_jerk, sign * j)]
    if t_const > 0:
        phases.append((t_const, 0.0))
    phases.append((t_jerk, -sign * j))
    return phases


def transition_length_m(v1_mps: float, v2_mps: float, lim: Limits) -> float:
    """Distance covered by :func:`transition_phases` (symmetric: mean speed x duration)."""
    duration = sum(d for d, _ in transition_phases(v1_mps, v2_mps, lim))
    return 0.5 * (v1_mps + v2_mps) * duration


def _consumption(v: list[float], i: int, lim: Limits, vi: float | None = None) -> float:
    """Length of plateau ``i`` used by its transitions (those lie in the faster plateau)."""
    vi = v[i] if vi is None else vi
    used = 0.0
    if v[i - 1] < vi:
        used += transition_length_m(v[i - 1], vi, lim)
    if v[i + 1] < vi:
        used += transition_length_m(vi, v[i + 1], lim)
    return used


def plan_plateaus(lengths_m: list[float], speeds_mps: list[float], lim: Limits) -> tuple[list[float], list[float]]:
    """Consistent plateaus for a rest-to-rest move.

    Inputs: limit intervals (lengths, speed caps), in order. Returns
    (lengths, speeds) with a zero-length standstill plateau at each end and
    every interior speed lowered where needed so its transitions fit.
    """
    lengths = [0.0] + list(lengths_m) + [0.0]
    speeds = [0.0] + list(speeds_mps) + [0.0]
    changed = True
    while changed:
        changed = False
        for i in range(1, len(speeds) - 1):
            if _consumption(speeds, i, lim) <= lengths[i] + LENGTH_EPS_M:
                continue
            lo, hi = 0.0, speeds[i]
            for _ in range(BISECTION_STEPS):
                mid = 0.5 * (lo + hi)
                if _consumption(speeds, i, lim, mid) <= lengths[i]:
                    lo = mid
                else:
                    hi = mid
            speeds[i] = lo
            changed = True
    # merge equal neighbours so no zero-length transitions remain
    out_l, out_v = [lengths[0]], [speeds[0]]
    for length, speed in zip(lengths[1:], speeds[1:], strict=True):
        if abs(speed - out_v[-1]) < SPEED_EPS_MPS and len(out_v) > 1 and speed > 0:
            out_l[-1] += length
        else:
            out_l.append(length)
            out_v.append(speed)
    return out_l, out_v


def move_phases(lengths_m: list[float], speeds_mps: list[float], lim: Limits) -> list[tuple[float, float]]:
    """Constant-jerk phases ``[(duration_s, jerk_mps3)]`` of one rest-to-rest move."""
    lengths, speeds = plan_plateaus(lengths_m, speeds_mps, lim)
    phases: list[tuple[float, float]] = []
    for i in range(len(speeds)):
        if 0 < i < len(speeds) - 1:
            cruise_m = lengths[i] - _consumption(speeds, i, lim)
            if cruise_m > LENGTH_EPS_M and speeds[i] > 0:
                phases.append((cruise_m / speeds[i], 0.0))
        if i + 1 < len(speeds):
            phases.extend(transition_phases(speeds[i], speeds[i + 1], lim))
    return phases


@dataclass(frozen=True)
class Motion:
    """Constant-jerk pieces along one time line.

    Arrays of shape (n_pieces,): ``t0_s`` piece start (relative drive time),
    ``sigma0_m``, ``v0_mps``, ``a0_mps2`` the state at piece start,
    ``jerk_mps3``, and ``leg`` (which leg's path the piece moves along).
    ``t_end_s`` is the end of the last piece.
    """

    t0_s: np.ndarray
    sigma0_m: np.ndarray
    v0_mps: np.ndarray
    a0_mps2: np.ndarray
    jerk_mps3: np.ndarray
    leg: np.ndarray
    t_end_s: float

    def evaluate(self, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """State at relative times ``t_s`` (any shape): sigma_m, v_mps, a_mps2, jerk_mps3, leg."""
        t_s = np.clip(np.asarray(t_s, dtype=float), 0.0, self.t_end_s)
        i = np.clip(np.searchsorted(self.t0_s, t_s, side="right") - 1, 0, len(self.t0_s) - 1)
        tau = t_s - self.t0_s[i]
        j, a0, v0 = self.jerk_mps3[i], self.a0_mps2[i], self.v0_mps[i]
        v = v0 + a0 * tau + 0.5 * j * tau**2
        return {
            "sigma_m": self.sigma0_m[i] + v0 * tau + 0.5 * a0 * tau**2 + j * tau**3 / 6.0,
            # the S-curves end exactly at rest; clip the last ulp of rounding
            "v_mps": np.maximum(v, 0.0),
            "a_mps2": a0 + j * tau,
            "jerk_mps3": j,
            "leg": self.leg[i],
        }

    def standstill_intervals(self) -> list[tuple[float, float]]:
        """(start, end) relative times of pieces at rest (speed and jerk zero)."""
        out: list[tuple[float, float]] = []
        ends = np.append(self.t0_s[1:], self.t_end_s)
        for t0, t1, v, a, j in zip(self.t0_s, ends, self.v0_mps, self.a0_mps2, self.jerk_mps3, strict=True):
            if abs(v) < SPEED_EPS_MPS and a == 0.0 and j == 0.0 and t1 > t0:
                if out and abs(out[-1][1] - t0) < 1e-9:
                    out[-1] = (out[-1][0], t1)
                else:
                    out.append((t0, t1))
        return out


class MotionBuilder:
    """Appends phases leg by leg, propagating the exact state across pieces."""

    def __init__(self) -> None:
        self._rows: list[tuple[float, float, float, float, float, int]] = []
        self.t_s = 0.0
        self._sigma = 0.0
        self._v = 0.0
        self._a = 0.0

    def start_leg(self) -> None:
        """A new leg starts at its path's origin, at rest."""
        self._sigma, self._v, self._a = 0.0, 0.0, 0.0

    def add(self, duration_s: float, jerk_mps3: float, leg: int) -> None:
        if duration_s <= 0:
            return
        self._rows.append((self.t_s, self._sigma, self._v, self._a, jerk_mps3, leg))
        d = duration_s
        self._sigma += self._v * d + 0.5 * self._a * d * d + jerk_mps3 * d**3 / 6.0
        self._v += self._a * d + 0.5 * jerk_mps3 * d * d
        self._a += jerk_mps3 * d
        self.t_s += d

    def rest(self, duration_s: float, leg: int) -> None:
        """Stand still (the S-curves end at rest up to rounding, made exact here)."""
        self._v, self._a = 0.0, 0.0
        self.add(duration_s, 0.0, leg)

    def build(self) -> Motion:
        rows = np.array(self._rows, dtype=float).reshape(-1, 6)
        return Motion(
            t0_s=rows[:, 0],
            sigma0_m=rows[:, 1],
            v0_mps=rows[:, 2],
            a0_mps2=rows[:, 3],
            jerk_mps3=rows[:, 4],
            leg=rows[:, 5].astype(int),
            t_end_s=self.t_s,
        )

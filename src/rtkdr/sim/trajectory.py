"""The true vehicle motion: legs of road, their speed profile, and the truth at any time.

A drive is a chain of :class:`Leg` s. Each leg is one :class:`~rtkdr.sim.road.Path`
driven from rest to rest, forwards (``direction = +1``) or in reverse
(``-1``: the path is traced backwards by the car, its nose pointing against
the direction of travel). Legs join at rest.

Kinematics (reference point = rear-axle centre; no side slip there, no roll,
no suspension pitch: the body pitch is the road slope)::

    path speed      v = d sigma/dt >= 0   (3D, what the wheels roll)
    horizontal      ds/dt = v cos(theta_path),  theta_path = atan(grade)
    heading rate    d psi/dt = kappa ds/dt   (psi = grid yaw of the NOSE)
    nose pitch      theta = direction * theta_path  (reversing uphill = nose down)
    body speed      u = direction * v ;  body accel  du/dt = direction * a
    body rates      p = psi_dot sin(theta),  q = -theta_dot,  r = psi_dot cos(theta)
    specific force  f_x = du/dt + g sin(theta)
                    f_y = r u
                    f_z = theta_dot u + g cos(theta)

(``q = -theta_dot`` because rotation about y (left) is positive nose DOWN;
the body rates are the ZYX Euler kinematics with zero roll.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.core.units import STANDARD_GRAVITY_MPS2
from rtkdr.sim.profile import Limits, Motion, MotionBuilder, move_phases
from rtkdr.sim.road import Path

GRAVITY_MPS2 = STANDARD_GRAVITY_MPS2  # the simulator's world has no latitude dependence
TIME_BISECTION_STEPS = 60
SIGMA_TOL_M = 1e-6
BREAK_MERGE_M = 1e-6  # speed-limit breaks closer than this are one break  # zone-crossing times to ~1e-15 of the leg duration


@dataclass(frozen=True)
class RoadSection:
    """A stretch ``[s0_m, s1_m)`` of a leg on one road.

    ``n_lanes`` lanes of the drive's lane width; the car drives in lane
    ``lane_index`` (0 = rightmost in the driving direction). ``labels`` go to
    segments.csv (e.g. ``("highway",)``).
    """

    road_id: str
    s0_m: float
    s1_m: float
    n_lanes: int
    lane_index: int
    speed_limit_mps: float
    labels: tuple[str, ...] = ()


@dataclass(frozen=True)
class Zone:
    """GNSS environment over ``[s0_m, s1_m)`` of a leg: ``open``, ``urban``, ``tunnel`` or ``underpass``."""

    s0_m: float
    s1_m: float
    kind: str


@dataclass(frozen=True)
class Stop:
    """Stop at ``s_m`` (horizontal, along the leg) for ``dwell_s``."""

    s_m: float
    dwell_s: float


@dataclass(frozen=True)
class Leg:
    """One rest-to-rest stretch of driving along ``path``; ``dwell_s`` at rest after its end."""

    path: Path
    direction: int
    roads: tuple[RoadSection, ...]
    zones: tuple[Zone, ...]
    stops: tuple[Stop, ...] = ()
    dwell_s: float = 0.0


def _speed_limits(leg: Leg, lateral_accel_mps2: float, min_curve_speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-constant speed cap along the leg in sigma: (breaks_m (n+1,), cap_mps (n,)).

    Cap = min(road limit, sqrt(a_lat / max |kappa| of the element)).
    """
    path = leg.path
    s_breaks = {0.0, path.length_m}
    s_breaks.update(float(b) for b in path.s_breaks_m)
    for r in leg.roads:
        s_breaks.update((r.s0_m, r.s1_m))
    s = np.array(sorted(b for b in s_breaks if 0.0 <= b <= path.length_m))
    s = s[np.concatenate([[True], np.diff(s) > BREAK_MERGE_M])]  # sums of element lengths differ by ulps
    s[-1] = path.length_m
    roads = sorted(leg.roads, key=lambda r: r.s0_m)
    caps = []
    for a, b in zip(s[:-1], s[1:], strict=True):
        mid = 0.5 * (a + b)
        road = next((r for r in reversed(roads) if r.s0_m <= mid), None)
        cap = road.speed_limit_mps if road else math.inf
        i = int(np.clip(np.searchsorted(path.s_breaks_m, mid, side="right") - 1, 0, len(path.elements) - 1))
        el = path.elements[i]
        kappa = max(abs(el.kappa_start), abs(el.kappa_end))
        if kappa > 0:
            cap = min(cap, max(min_curve_speed_mps, math.sqrt(lateral_accel_mps2 / kappa)))
        caps.append(cap)
    if not np.all(np.isfinite(caps)):
        raise ValueError("every part of a leg needs a road section with a speed limit")
    return path.sigma(s), np.array(caps)


def plan_motion(legs: list[Leg], limits: Limits, lateral_accel_mps2: float, min_curve_speed_mps: float, lead_in_s: float) -> Motion:
    """The drive's speed profile: lead-in at rest, then each leg's moves between its stops."""
    builder = MotionBuilder()
    builder.rest(lead_in_s, 0)
    for k, leg in enumerate(legs):
        builder.start_leg()
        breaks, caps = _speed_limits(leg, lateral_accel_mps2, min_curve_speed_mps)
        stop_sigmas = [float(leg.path.sigma(np.array([st.s_m]))[0]) for st in leg.stops]
        ends = stop_sigmas + [leg.path.sigma_length_m]
        dwells = [st.dwell_s for st in leg.stops] + [leg.dwell_s]
        start = 0.0
        for end, dwell in zip(ends, dwells, strict=True):
            lengths, speeds = [], []
            for a, b, cap in zip(breaks[:-1], breaks[1:], caps, strict=True):
                lo, hi = max(a, start), min(b, end)
                if hi - lo > 1e-9:
                    lengths.append(hi - lo)
                    speeds.append(float(cap))
            for duration, jerk in move_phases(lengths, speeds, limits):
                builder.add(duration, jerk, k)
            builder.rest(dwell, k)
            start = end
    return builder.build()


@dataclass(frozen=True)
class Truth:
    """The true state at times ``t_s`` (relative drive time), all arrays of shape (n,).

    Grid frame (see :mod:`rtkdr.sim.geodesy`): ``east_m, north_m`` of the
    rear-axle centre, ``up_m`` road height, ``yaw_rad`` grid yaw of the nose
    (unwrapped). ``pitch_rad`` nose-up positive (= road slope seen by the car).
    ``speed_mps`` body speed along x (negative in reverse), ``accel_mps2`` its
    derivative; ``yaw_rate_rps`` d(yaw)/dt; body rates ``p/q/r_rps`` (x, y, z);
    specific force ``f_x/f_y/f_z_mps2`` in the body frame; ``sigma_m`` 3D
    distance along the current leg; ``leg``; ``s_m`` horizontal arc length.
    """

    t_s: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    up_m: np.ndarray
    yaw_rad: np.ndarray
    pitch_rad: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    yaw_rate_rps: np.ndarray
    pitch_rate_rps: np.ndarray
    p_rps: np.ndarray
    q_rps: np.ndarray
    r_rps: np.ndarray
    f_x_mps2: np.ndarray
    f_y_mps2: np.ndarray
    f_z_mps2: np.ndarray
    sigma_m: np.ndarray
    s_m: np.ndarray
    leg: np.ndarray


def truth_at(legs: list[Leg], motion: Motion, t_s: np.ndarray) -> Truth:
    """Evaluate the exact truth at relative times ``t_s`` (shape (n,))."""
    t_s = np.asarray(t_s, dtype=float)
    m = motion.evaluate(t_s)
    n = t_s.shape[0]
    out = {k: np.zeros(n) for k in ("east_m", "north_m", "up_m", "yaw_rad", "pitch_rad", "speed_mps", "accel_mps2",
                                     "yaw_rate_rps", "pitch_rate_rps", "s_m")}
    for k, leg in enumerate(legs):
        sel = m["leg"] == k
        if not np.any(sel):
            continue
        path, d = leg.path, float(leg.direction)
        sigma, v, a = m["sigma_m"][sel], m["v_mps"][sel], m["a_mps2"][sel]
        s = np.clip(path.s_of_sigma(sigma), 0.0, path.length_m)
        grade = path.grade(s)
        cos_path = 1.0 / np.sqrt(1.0 + grade * grade)
        s_dot = v * cos_path
        east, north = path.position(s)
        out["east_m"][sel], out["north_m"][sel], out["up_m"][sel] = east, north, path.height(s)
        out["yaw_rad"][sel] = path.yaw(s) + (math.pi if d < 0 else 0.0)
        out["pitch_rad"][sel] = d * np.arctan(grade)
        out["speed_mps"][sel] = d * v
        out["accel_mps2"][sel] = d * a
        out["yaw_rate_rps"][sel] = path.curvature(s) * s_dot
        out["pitch_rate_rps"][sel] = d * path.grade_rate(s) * cos_path**2 * s_dot
        out["s_m"][sel] = s
    theta, theta_dot, psi_dot, u = out["pitch_rad"], out["pitch_rate_rps"], out["yaw_rate_rps"], out["speed_mps"]
    r = psi_dot * np.cos(theta)
    return Truth(
        t_s=t_s,
        p_rps=psi_dot * np.sin(theta),
        q_rps=-theta_dot,
        r_rps=r,
        f_x_mps2=out["accel_mps2"] + GRAVITY_MPS2 * np.sin(theta),
        f_y_mps2=r * u,
        f_z_mps2=theta_dot * u + GRAVITY_MPS2 * np.cos(theta),
        sigma_m=m["sigma_m"],
        leg=m["leg"],
        **out,
    )


def time_at_s(legs: list[Leg], motion: Motion, leg: int, s_m: float) -> float:
    """First relative time the car reaches horizontal ``s_m`` on ``leg`` (bisection on the exact motion)."""
    # the S-curves land on their target up to rounding: reaching within SIGMA_TOL_M counts
    sigma_target = float(legs[leg].path.sigma(np.array([s_m]))[0]) - SIGMA_TOL_M
    in_leg = motion.t0_s[motion.leg == leg]
    later = motion.t0_s[motion.leg > leg]
    lo, hi = float(in_leg[0]), float(later[0]) if later.size else motion.t_end_s
    for _ in range(TIME_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        st = motion.evaluate(np.array([mid]))
        if st["leg"][0] > leg or st["sigma_m"][0] >= sigma_target:
            hi = mid
        else:
            lo = mid
    return hi


def leg_time_span(motion: Motion, leg: int) -> tuple[float, float]:
    """(start, end) relative times of ``leg`` (its pieces, dwell included)."""
    in_leg = motion.t0_s[motion.leg == leg]
    later = motion.t0_s[motion.leg > leg]
    return float(in_leg[0]), float(later[0]) if later.size else motion.t_end_s

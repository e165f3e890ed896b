"""Road geometry: a horizontal alignment and a vertical profile along arc length.

Horizontal alignment
    A chain of elements whose curvature ``kappa`` [1/m] is linear in the
    horizontal arc length ``s_m``: :class:`Straight` (0), :class:`Arc`
    (constant) and :class:`Clothoid` (linear from one value to another).
    Curvature is positive turning LEFT, so the grid yaw (from grid east,
    counter-clockwise) obeys ``d yaw / ds = kappa`` and is a piecewise
    quadratic in ``s``. Positions ``east_m, north_m`` are the integral of
    ``(cos yaw, sin yaw)``; they are tabulated on a fine grid with 3-point
    Gauss-Legendre quadrature (exact to ~1e-12 m) and interpolated with cubic
    Hermite splines using the exact tangents.

Vertical profile
    The grade ``dh/ds`` (rise over horizontal run, 0.08 = 8 %) is piecewise
    linear in ``s`` between knots: road design's parabolic vertical curves.
    Height is its exact integral. The slope angle is ``atan(grade)``. The 3D
    distance along the road ``sigma_m`` (what the wheels roll) is the exact
    integral of ``sqrt(1 + grade^2)``; its inverse is found by Newton steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TABLE_STEP_M = 0.25  # tabulation step of the horizontal positions
NEWTON_ITERATIONS = 6  # s(sigma): dsigma/ds is within 0.4 % of 1 for |grade| < 9 %, converges in 3
_GL_NODES = np.array([-math.sqrt(3.0 / 5.0), 0.0, math.sqrt(3.0 / 5.0)])
_GL_WEIGHTS = np.array([5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0])


@dataclass(frozen=True)
class Straight:
    """A straight of ``length_m``."""

    length_m: float

    @property
    def kappa_start(self) -> float:
        return 0.0

    @property
    def kappa_end(self) -> float:
        return 0.0


@dataclass(frozen=True)
class Arc:
    """A circular arc: ``radius_m`` > 0 turns left, < 0 turns right."""

    length_m: float
    radius_m: float

    @property
    def kappa_start(self) -> float:
        return 1.0 / self.radius_m

    @property
    def kappa_end(self) -> float:
        return 1.0 / self.radius_m


@dataclass(frozen=True)
class Clothoid:
    """A transition: curvature linear from ``kappa_start_1pm`` to ``kappa_end_1pm`` [1/m]."""

    length_m: float
    kappa_start_1pm: float
    kappa_end_1pm: float

    @property
    def kappa_start(self) -> float:
        return self.kappa_start_1pm

    @property
    def kappa_end(self) -> float:
        return self.kappa_end_1pm


Element = Straight | Arc | Clothoid


def curve(angle_deg: float, radius_m: float, transition_m: float) -> list[Element]:
    """A bend of ``angle_deg`` (positive = left) at ``radius_m``, with clothoid spirals in and out.

    The arc's length is what is left of the turn after the two spirals (each
    spiral turns ``transition_m / (2 R)``). Raises if the spirals alone turn too far.
    """
    kappa = math.copysign(1.0 / radius_m, angle_deg)
    total_rad = math.radians(abs(angle_deg))
    spiral_rad = transition_m / (2.0 * radius_m)
    arc_rad = total_rad - 2.0 * spiral_rad
    if arc_rad < -1e-12:
        raise ValueError(f"curve of {angle_deg} deg at R={radius_m} m: transitions of {transition_m} m turn too far")
    out: list[Element] = []
    if transition_m > 0:
        out.append(Clothoid(transition_m, 0.0, kappa))
    if arc_rad > 0:
        out.append(Arc(arc_rad * radius_m, math.copysign(radius_m, angle_deg)))
    if transition_m > 0:
        out.append(Clothoid(transition_m, kappa, 0.0))
    return out


def curve_length_m(angle_deg: float, radius_m: float, transition_m: float) -> float:
    """Length of :func:`curve` (angle * R + one transition length)."""
    return math.radians(abs(angle_deg)) * radius_m + transition_m


@dataclass(frozen=True)
class GradeKnot:
    """The grade (rise/run) reached at horizontal distance ``s_m``; linear in between."""

    s_m: float
    grade: float


class Path:
    """One driven path (a lane centreline): horizontal alignment + vertical profile.

    Parameters: ``elements`` (chain, in driving order), start pose
    ``east0_m, north0_m, yaw0_rad`` (grid frame, yaw from grid east CCW),
    ``height0_m`` and ``grade_knots`` (sorted by ``s_m``; grade is held
    constant outside the knots; empty = level).
    """

    def __init__(
        self,
        elements: list[Element],
        east0_m: float = 0.0,
        north0_m: float = 0.0,
        yaw0_rad: float = 0.0,
        height0_m: float = 0.0,
        grade_knots: list[GradeKnot] | None = None,
    ) -> None:
        if not elements:
            raise ValueError("a path needs at least one element")
        self.elements = list(elements)
        lengths = np.array([e.length_m for e in elements], dtype=float)
        if np.any(lengths <= 0):
            raise ValueError("element lengths must be positive")
        self.s_breaks_m = np.concatenate([[0.0], np.cumsum(lengths)])
        self.length_m = float(self.s_breaks_m[-1])
        self._k0 = np.array([e.kappa_start for e in elements])
        self._k1 = np.array([e.kappa_end for e in elements])
        self._dk = (self._k1 - self._k0) / lengths  # dkappa/ds per element [1/m^2]
        # yaw at each element start (exact integral of the linear curvature)
        turn = self._k0 * lengths + 0.5 * self._dk * lengths**2
        self._yaw_breaks = yaw0_rad + np.concatenate([[0.0], np.cumsum(turn)])
        self.east0_m, self.north0_m, self.yaw0_rad = east0_m, north0_m, yaw0_rad
        self._tabulate(east0_m, north0_m)
        self._init_vertical(height0_m, grade_knots or [])

    # ---- horizontal ----------------------------------------------------------
    def _element_index(self, s_m: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.s_breaks_m, s_m, side="right") - 1, 0, len(self.elements) - 1)

    def curvature(self, s_m: np.ndarray) -> np.ndarray:
        """Curvature [1/m] at horizontal arc length ``s_m`` (positive = left)."""
        s_m = np.asarray(s_m, dtype=float)
        i = self._element_index(s_m)
        return self._k0[i] + self._dk[i] * (s_m - self.s_breaks_m[i])

    def yaw(self, s_m: np.ndarray) -> np.ndarray:
        """Grid yaw of the path tangent [rad], from grid east CCW (unwrapped)."""
        s_m = np.asarray(s_m, dtype=float)
        i = self._element_index(s_m)
        u = s_m - self.s_breaks_m[i]
        return self._yaw_breaks[i] + self._k0[i] * u + 0.5 * self._dk[i] * u**2

    def _tabulate(self, east0_m: float, north0_m: float) -> None:
        n = max(2, int(math.ceil(self.length_m / TABLE_STEP_M)) + 1)
        s = np.linspace(0.0, self.length_m, n)
        h = s[1] - s[0]
        mid = 0.5 * (s[:-1] + s[1:])
        # Gauss-Legendre nodes per cell; element breaks inside a cell cost only
        # a tiny local error because yaw stays C1 (curvature continuous) there.
        nodes = mid[:, None] + 0.5 * h * _GL_NODES[None, :]
        yaw_nodes = self.yaw(nodes)
        de = 0.5 * h * (np.cos(yaw_nodes) * _GL_WEIGHTS).sum(axis=1)
        dn = 0.5 * h * (np.sin(yaw_nodes) * _GL_WEIGHTS).sum(axis=1)
        self._s_tab = s
        self._e_tab = east0_m + np.concatenate([[0.0], np.cumsum(de)])
        self._n_tab = north0_m + np.concatenate([[0.0], np.cumsum(dn)])
        self._yaw_tab = self.yaw(s)

    def position(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(east_m, north_m) of the path at ``s_m``: cubic Hermite on the table with exact tangents."""
        s_m = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        h = self._s_tab[1] - self._s_tab[0]
        i = np.clip(((s_m - self._s_tab[0]) // h).astype(int), 0, len(self._s_tab) - 2)
        u = (s_m - self._s_tab[i]) / h
        h00 = 2 * u**3 - 3 * u**2 + 1
        h10 = u**3 - 2 * u**2 + u
        h01 = -2 * u**3 + 3 * u**2
        h11 = u**3 - u**2
        y0, y1 = self._yaw_tab[i], self._yaw_tab[i + 1]
        east = h00 * self._e_tab[i] + h10 * h * np.cos(y0) + h01 * self._e_tab[i + 1] + h11 * h * np.cos(y1)
        north = h00 * self._n_tab[i] + h10 * h * np.sin(y0) + h01 * self._n_tab[i + 1] + h11 * h * np.sin(y1)
        return east, north

    def end_pose(self) -> tuple[float, float, float, float]:
        """(east_m, north_m, yaw_rad, height_m) at the end of the path."""
        e, n = self.position(np.array([self.length_m]))
        return float(e[0]), float(n[0]), float(self.yaw(np.array([self.length_m]))[0]), float(self.height(np.array([self.length_m]))[0])

    def offset(self, s_m: np.ndarray, left_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Points ``left_m`` to the left of the path (a parallel lane line) at ``s_m``."""
        east, north = self.position(s_m)
        yaw = self.yaw(s_m)
        return east - left_m * np.sin(yaw), north + left_m * np.cos(yaw)

    # ---- vertical ------------------------------------------------------------
    def _init_vertical(self, height0_m: float, knots: list[GradeKnot]) -> None:
        if not knots:
            knots = [GradeKnot(0.0, 0.0)]
        ks = np.array([k.s_m for k in knots], dtype=float)
        kg = np.array([k.grade for k in knots], dtype=float)
        if np.any(np.diff(ks) <= 0):
            raise ValueError("grade knots must have increasing s_m")
        # extend with constant grade to cover the whole path
        ks = np.concatenate([[min(0.0, ks[0]) - 1.0], ks, [max(self.length_m, ks[-1]) + 1.0]])
        kg = np.concatenate([[kg[0]], kg, [kg[-1]]])
        self._vs, self._vg = ks, kg
        self._vdg = np.diff(kg) / np.diff(ks)  # dgrade/ds per piece [1/m]
        dh = 0.5 * (kg[:-1] + kg[1:]) * np.diff(ks)  # exact for linear grade
        h_knots = np.concatenate([[0.0], np.cumsum(dh)])
        sig_knots = np.concatenate([[0.0], np.cumsum(self._sigma_piece(kg[:-1], kg[1:], np.diff(ks)))])
        # shift so that height(0) = height0 and sigma(0) = 0
        self._vh = h_knots
        self._vsig = sig_knots
        self._vh = h_knots - self._height_raw(np.array([0.0]))[0] + height0_m
        self._vsig = sig_knots - self._sigma_raw(np.array([0.0]))[0]
        self.sigma_length_m = float(self.sigma(np.array([self.length_m]))[0])

    @staticmethod
    def _antideriv(g: np.ndarray) -> np.ndarray:
        """F(g) with F' = sqrt(1 + g^2)."""
        root = np.sqrt(1.0 + g * g)
        return 0.5 * (g * root + np.arcsinh(g))

    def _sigma_piece(self, g0: np.ndarray, g1: np.ndarray, length: np.ndarray) -> np.ndarray:
        dg = g1 - g0
        flat = np.abs(dg) < 1e-12
        safe = np.where(flat, 1.0, dg)
        curved = (self._antideriv(g1) - self._antideriv(g0)) * length / safe
        return np.where(flat, np.sqrt(1.0 + g0 * g0) * length, curved)

    def _vpiece(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        i = np.clip(np.searchsorted(self._vs, s_m, side="right") - 1, 0, len(self._vdg) - 1)
        return i, s_m - self._vs[i]

    def grade(self, s_m: np.ndarray) -> np.ndarray:
        """Road grade dh/ds (rise over horizontal run) at ``s_m``."""
        s_m = np.asarray(s_m, dtype=float)
        i, u = self._vpiece(s_m)
        return self._vg[i] + self._vdg[i] * u

    def grade_rate(self, s_m: np.ndarray) -> np.ndarray:
        """d(grade)/ds [1/m] at ``s_m`` (piecewise constant)."""
        i, _ = self._vpiece(np.asarray(s_m, dtype=float))
        return self._vdg[i]

    def _height_raw(self, s_m: np.ndarray) -> np.ndarray:
        i, u = self._vpiece(s_m)
        return self._vh[i] + self._vg[i] * u + 0.5 * self._vdg[i] * u**2

    def height(self, s_m: np.ndarray) -> np.ndarray:
        """Road height [m] at ``s_m``."""
        return self._height_raw(np.asarray(s_m, dtype=float))

    def _sigma_raw(self, s_m: np.ndarray) -> np.ndarray:
        i, u = self._vpiece(s_m)
        g0 = self._vg[i]
        return self._vsig[i] + self._sigma_piece(g0, g0 + self._vdg[i] * u, u)

    def sigma(self, s_m: np.ndarray) -> np.ndarray:
        """3D distance along the road [m] from the path start to horizontal ``s_m``."""
        return self._sigma_raw(np.asarray(s_m, dtype=float))

    def s_of_sigma(self, sigma_m: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`sigma`: horizontal arc length for a rolled 3D distance."""
        sigma_m = np.asarray(sigma_m, dtype=float)
        s = sigma_m.copy()
        for _ in range(NEWTON_ITERATIONS):
            g = self.grade(s)
            s = s - (self.sigma(s) - sigma_m) / np.sqrt(1.0 + g * g)
        return s

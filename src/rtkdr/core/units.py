"""Unit conversion factors, one definition each (SI inside: metres, seconds, radians, m/s).

Multiply a value in the unit on the left to get it in the unit on the right:
``yaw_rate_rps = yaw_rate_dps * DEG_TO_RAD``. Each factor is written as the
expression the modules used before (``math.pi / 180.0``, ``1.0 / 3.6``, ...),
so adopting this module changes no result by a single bit; where a module
divides (``v / 3.6``) it divides by ``MPS_TO_KMH`` for the same reason.

Standard library only: ``rtkdr.core`` imports with numpy alone.
"""

from __future__ import annotations

import math

DEG_TO_RAD: float = math.pi / 180.0
"""degrees -> radians (also deg/s -> rad/s, deg/s^2 -> rad/s^2)."""

RAD_TO_DEG: float = 180.0 / math.pi
"""radians -> degrees (also rad/s -> deg/s)."""

STANDARD_GRAVITY_MPS2: float = 9.80665
"""Standard gravity g0 [m/s^2] (CGPM 1901; no latitude dependence): g -> m/s^2."""

KMH_TO_MPS: float = 1.0 / 3.6
"""km/h -> m/s."""

MPS_TO_KMH: float = 3.6
"""m/s -> km/h (divide a km/h value by this for m/s where the code divides)."""

MPH_TO_MPS: float = 0.44704
"""statute miles per hour -> m/s (exact: 1609.344 m / 3600 s)."""

KNOT_TO_MPS: float = 1852.0 / 3600.0
"""knots (nautical miles per hour) -> m/s (exact: 1852 m / 3600 s)."""

MPS_TO_KNOT: float = 3600.0 / 1852.0
"""m/s -> knots (NMEA RMC/VTG speeds)."""

MM_TO_M: float = 1e-3
"""millimetres -> metres."""

MS_TO_S: float = 1e-3
"""milliseconds -> seconds."""

NS_TO_S: float = 1e-9
"""nanoseconds -> seconds."""

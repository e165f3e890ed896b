"""The simulator's local plane and its link to WGS84 (pyproj).

The drive is simulated in a transverse Mercator grid centred on the scenario
origin (``+proj=tmerc +lat_0 +lon_0 +k=1 +x_0=0 +y_0=0 +ellps=WGS84``), so
the grid is conformal and its meridian convergence is ~0 near the origin but
not zero a few km away. Compass headings are therefore computed against
TRUE north at each point: the direction of true north in the grid is found
by projecting a point a small step north in latitude.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pyproj import CRS, Transformer

NORTH_STEP_DEG = 1e-5  # ~1.1 m: a finite-difference step small enough for the convergence angle


@dataclass(frozen=True)
class LocalGrid:
    """A transverse Mercator plane centred on (``lat0_deg``, ``lon0_deg``)."""

    lat0_deg: float
    lon0_deg: float

    @property
    def proj4(self) -> str:
        return f"+proj=tmerc +lat_0={self.lat0_deg!r} +lon_0={self.lon0_deg!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"

    def _to_geo(self) -> Transformer:
        return Transformer.from_crs(CRS.from_proj4(self.proj4), CRS.from_epsg(4326), always_xy=True)

    def _to_grid(self) -> Transformer:
        return Transformer.from_crs(CRS.from_epsg(4326), CRS.from_proj4(self.proj4), always_xy=True)

    def to_latlon(self, east_m: np.ndarray, north_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grid (east_m, north_m) -> (lat_deg, lon_deg), WGS84."""
        lon, lat = self._to_geo().transform(np.asarray(east_m, dtype=float), np.asarray(north_m, dtype=float))
        return np.asarray(lat), np.asarray(lon)

    def to_grid(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 (lat_deg, lon_deg) -> grid (east_m, north_m)."""
        east, north = self._to_grid().transform(np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float))
        return np.asarray(east), np.asarray(north)

    def true_north_yaw_rad(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
        """Grid yaw (from grid east, CCW) of the TRUE north direction at each point [rad]."""
        e0, n0 = self.to_grid(lat_deg, lon_deg)
        e1, n1 = self.to_grid(np.asarray(lat_deg) + NORTH_STEP_DEG, lon_deg)
        return np.arctan2(n1 - n0, e1 - e0)

    def compass_deg(self, yaw_rad: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
        """True compass heading [deg, clockwise from true north, [0, 360)] of grid yaw ``yaw_rad``.

        The grid is conformal, so the angle between true north and the nose is
        the same in the grid as on the ellipsoid.
        """
        north_yaw = self.true_north_yaw_rad(lat_deg, lon_deg)
        return np.mod(np.degrees(north_yaw - np.asarray(yaw_rad)), 360.0)

"""The drive's plane: geodetic <-> grid with pyproj.

Default: a transverse Mercator centred on the drive (scale 1 at its centre,
meridian convergence ~0 near it). ``utm`` picks the UTM zone of the drive's
centre; any other text is handed to pyproj as a CRS (e.g. ``EPSG:5186``,
Korea's central-belt TM).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from rtkdr.core.angles import HALF_PI, compass_deg_from_yaw  # noqa: F401 (the scalar reference)

WGS84 = "EPSG:4326"
CONVERGENCE_DLAT_DEG = 1e-4  # finite-difference step for the grid convergence (~11 m)


def compass_deg_from_yaw_array(yaw_rad: np.ndarray) -> np.ndarray:
    """:func:`rtkdr.core.angles.compass_deg_from_yaw` over an array, bit for bit (nan stays nan).

    np.degrees multiplies by the same 180/pi as math.degrees, and np.mod is Python's float %
    (fmod, then the divisor's sign); tests/test_columnar_io.py checks it against the scalar function.
    """
    with np.errstate(invalid="ignore"):  # an infinite yaw is nan, as the scalar path makes it
        heading = np.mod(np.degrees(HALF_PI - yaw_rad), 360.0)
    return np.where(heading >= 360.0, 0.0, heading)


class ProjectionError(ValueError):
    pass


def fix_latlon(fixes) -> tuple[np.ndarray, np.ndarray]:
    """(lat_deg, lon_deg) arrays (F,) of GNSS fixes (anything with ``lat_deg``, ``lon_deg``)."""
    return np.array([g.lat_deg for g in fixes], dtype=float), np.array([g.lon_deg for g in fixes], dtype=float)


def crs_for_drive(spec: str, lat0_deg: float, lon0_deg: float) -> CRS:
    """The CRS named by ``spec`` ('tm', 'utm' or a pyproj string), for a drive centred at lat0/lon0."""
    if spec == "tm":
        return CRS.from_proj4(f"+proj=tmerc +lat_0={lat0_deg:.9f} +lon_0={lon0_deg:.9f} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs")
    if spec == "utm":
        zone = int(math.floor((lon0_deg + 180.0) / 6.0)) % 60 + 1
        return CRS.from_epsg((32600 if lat0_deg >= 0 else 32700) + zone)
    try:
        crs = CRS.from_user_input(spec)
    except CRSError as exc:
        raise ProjectionError(f"projection.crs '{spec}' is not a CRS pyproj knows: {exc}") from exc
    if not crs.is_projected:
        raise ProjectionError(f"projection.crs '{spec}' is not a projected (planar) CRS")
    return crs


@dataclass(frozen=True)
class Plane:
    """A projected plane: ``to_grid`` / ``to_geodetic`` on arrays, in metres and degrees."""

    crs: CRS
    _fwd: Transformer = field(repr=False, compare=False)
    _inv: Transformer = field(repr=False, compare=False)

    @classmethod
    def for_drive(cls, spec: str, lat_deg: np.ndarray, lon_deg: np.ndarray) -> "Plane":
        """The plane for a drive whose fixes are lat/lon [deg]; centred on their mid-range."""
        lat = np.asarray(lat_deg, dtype=float)
        lon = np.asarray(lon_deg, dtype=float)
        ok = np.isfinite(lat) & np.isfinite(lon)
        if not ok.any():
            raise ProjectionError("no finite latitude/longitude to centre the plane on")
        lat0 = 0.5 * (lat[ok].min() + lat[ok].max())
        lon0 = 0.5 * (lon[ok].min() + lon[ok].max())
        return _plane_for(threading.get_ident(), spec, float(lat0), float(lon0))

    @classmethod
    def from_crs(cls, crs: CRS) -> "Plane":
        return cls(crs, Transformer.from_crs(WGS84, crs, always_xy=True), Transformer.from_crs(crs, WGS84, always_xy=True))

    @property
    def description(self) -> str:
        """A readable name: the CRS name, or its PROJ string for a custom plane (e.g. the drive's TM)."""
        name = self.crs.name
        return self.crs.srs if name in ("", "unknown") else name  # srs: the string the plane was made from

    def to_grid(self, lat_deg, lon_deg) -> tuple[np.ndarray, np.ndarray]:
        """Geodetic [deg] -> (east_m, north_m) in the plane."""
        e, n = self._fwd.transform(np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float))
        return np.asarray(e, dtype=float), np.asarray(n, dtype=float)

    def fixes_to_grid(self, fixes) -> tuple[np.ndarray, np.ndarray]:
        """GNSS fixes (anything with ``lat_deg``, ``lon_deg``) -> (east_m, north_m) arrays (F,) in the plane."""
        return self.to_grid(*fix_latlon(fixes))

    def to_geodetic(self, east_m, north_m) -> tuple[np.ndarray, np.ndarray]:
        """(east_m, north_m) -> (lat_deg, lon_deg)."""
        lon, lat = self._inv.transform(np.asarray(east_m, dtype=float), np.asarray(north_m, dtype=float))
        return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)

    def convergence_rad(self, lat_deg, lon_deg) -> np.ndarray:
        """Grid azimuth of true north (clockwise from grid north) [rad] at each point."""
        lat = np.asarray(lat_deg, dtype=float)
        e0, n0 = self.to_grid(lat, lon_deg)
        e1, n1 = self.to_grid(lat + CONVERGENCE_DLAT_DEG, lon_deg)
        return np.arctan2(e1 - e0, n1 - n0)

    def true_heading_deg(self, yaw_rad: np.ndarray, lat_deg, lon_deg) -> np.ndarray:
        """Grid yaw [rad] -> true compass heading [deg], [0, 360)."""
        grid = compass_deg_from_yaw_array(np.asarray(yaw_rad, dtype=float))
        return np.mod(grid - np.degrees(self.convergence_rad(lat_deg, lon_deg)), 360.0)

    def grid_yaw_rad(self, true_heading_deg, lat_deg, lon_deg) -> np.ndarray:
        """True compass heading [deg] -> grid yaw [rad] (from grid east, counter-clockwise)."""
        grid_heading = np.radians(np.asarray(true_heading_deg, dtype=float)) + self.convergence_rad(lat_deg, lon_deg)
        return np.mod(0.5 * np.pi - grid_heading + np.pi, 2 * np.pi) - np.pi


@lru_cache(maxsize=16)
def _plane_for(thread_id: int, spec: str, lat0_deg: float, lon0_deg: float) -> Plane:
    """One Plane per thread, CRS and centre: building pyproj's two transformers costs ~35 ms each, and a run
    asks for the drive's plane more than once (the replay, the wheel-speed check, the evaluation). Per thread:
    a pyproj Transformer is not to be shared between threads."""
    return Plane.from_crs(crs_for_drive(spec, lat0_deg, lon0_deg))

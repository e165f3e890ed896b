"""Lane map of the simulated roads, in the rtkdr lane format (GeoJSON).

The car's path IS the centreline of the lane it drives in; the other lanes
of a road and the lane lines are parallel offsets of it (``width_m`` apart,
to the left for higher lane indices: index 0 is the rightmost lane in the
driving direction). Format: see docs/simulator.md, "Lane map format".
"""

from __future__ import annotations

import math

import numpy as np

from rtkdr.sim.geodesy import LocalGrid
from rtkdr.sim.trajectory import Leg, RoadSection

LANE_FORMAT = "rtkdr-lanes"
LANE_FORMAT_VERSION = 1
POINT_STEP_M = 1.0  # along the driven path; offset lines stay under 2 m/point while |kappa * offset| < 1
COORD_DECIMALS = 9  # 1e-9 deg ~ 0.1 mm
END_TOL_M = 1e-6  # element-length sums differ by ulps


def lane_id(road_id: str, index: int) -> str:
    return f"{road_id}/{index}"


def _roads(leg: Leg) -> list[RoadSection]:
    """Consecutive sections of the same road merged (speed limits may split a road)."""
    merged: list[RoadSection] = []
    for r in sorted(leg.roads, key=lambda r: r.s0_m):
        if merged and merged[-1].road_id == r.road_id:
            prev = merged[-1]
            if (prev.n_lanes, prev.lane_index) != (r.n_lanes, r.lane_index):
                raise ValueError(f"road {r.road_id}: lane layout changes inside the road")
            merged[-1] = RoadSection(prev.road_id, prev.s0_m, r.s1_m, prev.n_lanes, prev.lane_index, prev.speed_limit_mps, prev.labels)
        else:
            merged.append(r)
    return merged


def _line(grid: LocalGrid, leg: Leg, s0: float, s1: float, left_m: float) -> list[list[float]]:
    n = max(2, int(math.ceil((s1 - s0) / POINT_STEP_M)) + 1)
    s = np.linspace(s0, s1, n)
    # a lane of a reverse leg runs the way the car travels along the path
    east, north = leg.path.offset(s, left_m)
    lat, lon = grid.to_latlon(east, north)
    return [[round(float(a), COORD_DECIMALS), round(float(b), COORD_DECIMALS)] for a, b in zip(lon, lat, strict=True)]


def lane_map(legs: list[Leg], grid: LocalGrid, lane_width_m: float) -> dict:
    """The lane map as a GeoJSON-able dict (FeatureCollection)."""
    features = []
    seen: set[str] = set()
    for leg in legs:
        for road in _roads(leg):
            if road.road_id in seen:
                raise ValueError(f"road id {road.road_id!r} used twice")
            seen.add(road.road_id)
            for j in range(road.n_lanes):
                features.append({
                    "type": "Feature",
                    "geometry": {"type": "LineString",
                                 "coordinates": _line(grid, leg, road.s0_m, road.s1_m, (j - road.lane_index) * lane_width_m)},
                    "properties": {"kind": "lane", "lane_id": lane_id(road.road_id, j), "road_id": road.road_id,
                                   "index": j, "width_m": lane_width_m},
                })
            for b in range(road.n_lanes + 1):
                left = (b - road.lane_index - 0.5) * lane_width_m
                features.append({
                    "type": "Feature",
                    "geometry": {"type": "LineString", "coordinates": _line(grid, leg, road.s0_m, road.s1_m, left)},
                    "properties": {"kind": "boundary", "road_id": road.road_id, "index": b,
                                   "style": "solid" if b in (0, road.n_lanes) else "dashed"},
                })
    return {"type": "FeatureCollection", "properties": {"format": LANE_FORMAT, "version": LANE_FORMAT_VERSION},
            "features": features}


def lane_ids_at(legs: list[Leg], leg_index: np.ndarray, s_m: np.ndarray) -> np.ndarray:
    """The lane the truth is in, per sample (``""`` where no road section covers it)."""
    out = np.full(len(s_m), "", dtype=object)
    for k, leg in enumerate(legs):
        sel = leg_index == k
        for road in leg.roads:
            last = road.s1_m >= leg.path.length_m - END_TOL_M  # the last road holds the car parked at the end
            inside = sel & (s_m >= road.s0_m) & ((s_m < road.s1_m) | last)
            out[inside] = lane_id(road.road_id, road.lane_index)
    return out

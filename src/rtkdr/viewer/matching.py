"""Lane matching: which lane of the HD map a track is in, epoch by epoch.

The paper checked its reference against a lane-level HD map by comparing the
lane the car really drove in with the lane of the reference trajectory; here
the same check compares the fused track's lane with the reference's lane.

A lane is the polygon of its centreline buffered by ``width_m / 2`` with flat
caps, in the drive's plane (``east_m``, ``north_m``). A point is in the lane
whose polygon contains it (edge included); where polygons overlap (joins, merges) the lane with
the nearest centreline wins; outside every polygon the lane is ``""``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

try:
    import shapely
    from shapely.geometry import LineString, Polygon
except ImportError as exc:  # an optional dependency: say which extra brings it
    raise ImportError(f"lane maps need shapely: pip install 'rtkdr[viewer]' ({exc})") from exc

from rtkdr.eval.metrics import MAX_GAP_S, interpolate_track
from rtkdr.io.drive import Reference
from rtkdr.io.projection import Plane
from rtkdr.io.track import Track
from rtkdr.viewer.lanes import LaneMap

NO_LANE = ""


@dataclass(frozen=True)
class PlaneLane:
    """A lane in the plane: centreline and polygon (shapely, metres)."""

    lane_id: str
    road_id: str
    index: int
    width_m: float
    centreline: LineString
    polygon: Polygon


@dataclass(frozen=True)
class PlaneLanes:
    """All lanes of a map in one plane, ready for point queries."""

    lanes: tuple[PlaneLane, ...]

    @classmethod
    def of(cls, lane_map: LaneMap, plane: Plane) -> "PlaneLanes":
        out = []
        for lane in lane_map.lanes:
            e, n = plane.to_grid(lane.lat_deg, lane.lon_deg)
            line = LineString(np.column_stack([e, n]))
            # flat caps: a lane ends where its centreline ends, not half a width beyond
            poly = line.buffer(lane.width_m / 2.0, cap_style="flat", join_style="round")
            out.append(PlaneLane(lane.lane_id, lane.road_id, lane.index, lane.width_m, line, poly))
        return cls(tuple(out))

    def lane_ids_at(self, east_m: np.ndarray, north_m: np.ndarray) -> np.ndarray:
        """lane_id at each point (shape (n,) object array); ``""`` outside every lane or at nan points."""
        e = np.asarray(east_m, dtype=float)
        n = np.asarray(north_m, dtype=float)
        ids = np.full(len(e), NO_LANE, dtype=object)
        if not self.lanes or len(e) == 0:
            return ids
        ok = np.isfinite(e) & np.isfinite(n)
        inside = np.zeros((len(self.lanes), len(e)), bool)
        for k, lane in enumerate(self.lanes):
            # on the edge counts as inside (a shared lane line is then a tie, settled by the nearest centreline)
            inside[k, ok] = shapely.intersects_xy(lane.polygon, e[ok], n[ok])
        count = inside.sum(axis=0)
        one = count == 1
        ids[one] = np.array([self.lanes[k].lane_id for k in np.argmax(inside[:, one], axis=0)], dtype=object)
        tie = np.flatnonzero(count > 1)
        if len(tie):
            pts = shapely.points(e[tie], n[tie])
            dist = np.array([shapely.distance(lane.centreline, pts) for lane in self.lanes])
            dist = np.where(inside[:, tie], dist, np.inf)
            ids[tie] = np.array([self.lanes[k].lane_id for k in np.argmin(dist, axis=0)], dtype=object)
        return ids


@dataclass(frozen=True)
class LaneMatch:
    """Lane of the reference and of a track at each reference epoch (shape (n,) arrays).

    ``rate`` = ``n_matched / n_reference_in_lane``: the share of reference epochs
    in a lane at which the track is in the same lane. An epoch where the track
    has no position counts as not matched (nan if the reference is never in a lane).
    """

    track_name: str
    t_s: np.ndarray
    reference_lane: np.ndarray
    track_lane: np.ndarray
    n_reference_in_lane: int
    n_matched: int
    rate: float


def match_lanes(
    track: Track,
    reference: Reference,
    lanes: PlaneLanes,
    plane: Plane,
    track_name: str = "GNSS+DR",
    max_gap_s: float = MAX_GAP_S,
) -> LaneMatch:
    """Lane of ``reference`` and of ``track`` (interpolated in time, as the evaluation does) at every reference epoch."""
    re, rn = plane.to_grid(reference.lat_deg, reference.lon_deg)
    te, tn = plane.to_grid(track.lat_deg, track.lon_deg)
    pe, pn, _ = interpolate_track(track, np.asarray(reference.t_s, float), te, tn, max_gap_s)
    ref_lane = lanes.lane_ids_at(re, rn)
    trk_lane = lanes.lane_ids_at(pe, pn)
    in_lane = ref_lane != NO_LANE
    matched = in_lane & (trk_lane == ref_lane)
    n_in, n_ok = int(in_lane.sum()), int(matched.sum())
    return LaneMatch(track_name, np.asarray(reference.t_s, float), ref_lane, trk_lane, n_in, n_ok,
                     n_ok / n_in if n_in else math.nan)


def lane_sequence(t_s: np.ndarray, lane_ids: np.ndarray) -> list[tuple[float, float, str]]:
    """Runs of one lane: (t_start_s, t_end_s, lane_id), lane ``""`` = outside every lane."""
    out: list[tuple[float, float, str]] = []
    if len(t_s) == 0:
        return out
    start = 0
    for i in range(1, len(t_s) + 1):
        if i == len(t_s) or lane_ids[i] != lane_ids[start]:
            out.append((float(t_s[start]), float(t_s[i - 1]), str(lane_ids[start])))
            start = i
    return out

"""Named presets: routes (roads, zones, stops, grades) and their default parameters.

Each preset has its own frozen route dataclass (the ``route.*`` keys of
``--set``), a builder that turns it into legs, and parameter defaults
(``gnss.*``, ``yaw.*`` ...) that make it the test it is meant to be. All
preset routes start at the scenario origin (grid 0, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

from rtkdr.sim.params import KPH_PER_MPS, GnssParams, SimParams
from rtkdr.sim.road import Element, GradeKnot, Path, Straight, curve, curve_length_m
from rtkdr.sim.trajectory import Leg, RoadSection, Stop, Zone

PANGYO_LAT_DEG, PANGYO_LON_DEG = 37.40, 127.10  # Pangyo techno valley, Seongnam, Korea
# A Korean expressway origin (Gyeongbu expressway near Osan); same TM treatment
HIGHWAY_LAT_DEG, HIGHWAY_LON_DEG = 37.16, 127.07


def kph(v_kph: float) -> float:
    """km/h -> m/s (presets are written in the units road signs use)."""
    return v_kph / KPH_PER_MPS


@dataclass(frozen=True)
class Route:
    """A built route: the legs plus bursts the preset insists on ((leg, s_m, peak_m), ...)."""

    legs: tuple[Leg, ...]
    scripted_bursts: tuple[tuple[int, float, float], ...] = ()


class LegBuilder:
    """Chains roads into one leg's path, keeping sections, zones, stops and grades in step."""

    def __init__(self, east0_m: float = 0.0, north0_m: float = 0.0, yaw0_rad: float = 0.0, height0_m: float = 0.0) -> None:
        self.start = (east0_m, north0_m, yaw0_rad, height0_m)
        self.elements: list[Element] = []
        self.s_m = 0.0
        self.roads: list[RoadSection] = []
        self.zones: list[Zone] = []
        self.stops: list[Stop] = []
        self.knots: list[GradeKnot] = []

    def road(self, road_id: str, elements: list[Element], speed_mps: float, n_lanes: int = 2, lane: int = 0,
             zone: str = "open", labels: tuple[str, ...] = ()) -> float:
        """Append a road; returns its start s_m."""
        s0 = self.s_m
        self.elements.extend(elements)
        self.s_m += sum(e.length_m for e in elements)
        self.roads.append(RoadSection(road_id, s0, self.s_m, n_lanes, lane, speed_mps, labels))
        self.zone(s0, self.s_m, zone)
        return s0

    def zone(self, s0_m: float, s1_m: float, kind: str) -> None:
        """Set the GNSS environment over [s0, s1), splitting what was there."""
        kept: list[Zone] = []
        for z in self.zones:
            if z.s1_m <= s0_m or z.s0_m >= s1_m:
                kept.append(z)
                continue
            if z.s0_m < s0_m:
                kept.append(Zone(z.s0_m, s0_m, z.kind))
            if z.s1_m > s1_m:
                kept.append(Zone(s1_m, z.s1_m, z.kind))
        kept.append(Zone(s0_m, s1_m, kind))
        self.zones = sorted(kept, key=lambda z: z.s0_m)

    def stop(self, s_m: float, dwell_s: float) -> None:
        self.stops.append(Stop(s_m, dwell_s))

    def grade(self, s_m: float, grade: float) -> None:
        """Grade knot at absolute s_m (linear grade between knots)."""
        self.knots.append(GradeKnot(s_m, grade))

    def build(self, direction: int = 1, dwell_s: float = 0.0) -> Leg:
        e0, n0, y0, h0 = self.start
        path = Path(self.elements, e0, n0, y0, h0, sorted(self.knots, key=lambda k: k.s_m))
        return Leg(path, direction, tuple(self.roads), tuple(self.zones), tuple(sorted(self.stops, key=lambda s: s.s_m)), dwell_s)


def _after(leg: Leg, reverse: bool) -> tuple[float, float, float, float]:
    """Start pose of the next leg's path: this leg's end, tangent flipped if the direction flips."""
    e, n, yaw, h = leg.path.end_pose()
    return e, n, yaw + (math.pi if reverse else 0.0), h


# --------------------------------------------------------------------------- open-highway
@dataclass(frozen=True)
class HighwayRoute:
    cruise_speed_mps: float = kph(110.0)
    tunnel_speed_mps: float = kph(100.0)
    tunnel_length_m: float = 200.0
    ramp_speed_mps: float = kph(60.0)
    overpass_length_m: float = 30.0  # bridges over the road: short GNSS gaps
    lane: int = 1  # of 3


def build_highway(r: HighwayRoute, p: SimParams) -> Route:
    b = LegBuilder(height0_m=p.origin_height_m)
    hw = ("highway",)
    b.road("ramp-in", [Straight(150.0)] + curve(-60.0, 250.0, 60.0) + [Straight(250.0)], r.ramp_speed_mps, 1, 0, labels=hw)
    s1 = b.road("hwy-1", [Straight(2500.0)] + curve(20.0, 2000.0, 200.0) + [Straight(2200.0)] + curve(-25.0, 1500.0, 200.0)
                + [Straight(2500.0)], r.cruise_speed_mps, 3, r.lane, labels=hw)
    b.zone(s1 + 1800.0, s1 + 1800.0 + r.overpass_length_m, "underpass")
    b.zone(s1 + 6200.0, s1 + 6200.0 + r.overpass_length_m, "underpass")
    b.road("hwy-tunnel-approach", [Straight(400.0)], r.tunnel_speed_mps, 3, r.lane, labels=hw)
    st = b.road("hwy-tunnel", [Straight(r.tunnel_length_m)], r.tunnel_speed_mps, 3, r.lane, zone="tunnel", labels=hw + ("tunnel",))
    b.road("hwy-2", [Straight(300.0)] + curve(15.0, 2500.0, 200.0) + [Straight(1500.0)] + curve(-30.0, 1800.0, 200.0)
           + [Straight(1000.0)], r.cruise_speed_mps, 3, r.lane, labels=hw)
    b.road("ramp-out", [Straight(200.0)] + curve(-45.0, 200.0, 60.0) + [Straight(300.0)], r.ramp_speed_mps, 1, 0, labels=hw)
    # gentle rolling terrain: +/- 2 % with long vertical curves
    for s, g in ((500, 0.0), (900, 0.02), (2000, 0.02), (2600, -0.015), (4200, -0.015), (4800, 0.01), (7000, 0.01),
                 (7600, -0.02), (st - 400, -0.02), (st - 100, 0.0), (st + r.tunnel_length_m + 500, 0.0),
                 (st + r.tunnel_length_m + 1100, 0.015), (st + r.tunnel_length_m + 2200, 0.015), (st + r.tunnel_length_m + 2800, 0.0)):
        b.grade(float(s), g)
    return Route((b.build(dwell_s=10.0),))


# --------------------------------------------------------------------------- urban-canyon
@dataclass(frozen=True)
class UrbanRoute:
    arterial_speed_mps: float = kph(60.0)
    city_speed_mps: float = kph(50.0)
    tunnel_length_m: float = 500.0
    tunnel_speed_mps: float = kph(60.0)
    light_dwell_s: float = 25.0  # red light
    queue_stops: int = 4  # stop-and-go creeping in a queue
    queue_gap_m: float = 12.0
    queue_dwell_s: float = 6.0
    glass_tower_peak_m: float = 14.0  # the one burst every seed gets (a known bad corner)


def _intersection(angle_deg: float) -> list[Element]:
    return curve(angle_deg, 12.0, 6.0)


def build_urban(r: UrbanRoute, p: SimParams) -> Route:
    b = LegBuilder(yaw0_rad=math.radians(90.0), height0_m=p.origin_height_m)
    # A: suburban arterial, open sky (good RTK for the calibrations), a roundabout, two lights
    a1 = b.road("pangyo-ro-1", [Straight(600.0)] + curve(30.0, 400.0, 50.0) + [Straight(500.0)], r.arterial_speed_mps, 3, 1)
    b.stop(a1 + 550.0, r.light_dwell_s)
    b.road("pangyo-ro-turn", _intersection(90.0), r.arterial_speed_mps, 1, 0)
    b.road("daewangpangyo-ro", [Straight(600.0)], r.arterial_speed_mps, 2, 0)
    # roundabout: bear right onto it, circulate counter-clockwise, bear right off it (net left turn)
    b.road("roundabout", curve(-40.0, 25.0, 8.0) + curve(170.0, 18.0, 8.0) + curve(-40.0, 25.0, 8.0), r.arterial_speed_mps, 1, 0)
    a5 = b.road("unjung-ro", [Straight(400.0)] + curve(-20.0, 300.0, 40.0) + [Straight(300.0)], r.arterial_speed_mps, 2, 1)
    b.stop(a5 + 350.0, r.light_dwell_s)
    b.road("unjung-turn", _intersection(-90.0), r.arterial_speed_mps, 1, 0)
    b.road("sampyeong-ro", [Straight(350.0)], r.arterial_speed_mps, 2, 0)
    # B: downtown canyon: high-rises, multipath, stop-and-go, intersections, a 500 m tunnel
    c1 = b.road("techno-1", [Straight(400.0)], r.city_speed_mps, 2, 0, zone="urban")
    for i in range(r.queue_stops):
        b.stop(c1 + 250.0 + i * r.queue_gap_m, r.queue_dwell_s)
    b.road("techno-turn", _intersection(90.0), r.city_speed_mps, 1, 0, zone="urban")
    c3 = b.road("techno-2", [Straight(400.0)], r.city_speed_mps, 2, 1, zone="urban")
    b.stop(c3 + 370.0, r.light_dwell_s)
    b.road("techno-turn-2", _intersection(-90.0), r.city_speed_mps, 1, 0, zone="urban")
    b.road("tunnel-approach", [Straight(200.0)], r.tunnel_speed_mps, 2, 0, zone="urban")
    bend = (20.0, 600.0, 40.0)  # a gentle bend inside the tunnel (angle_deg, radius_m, transition_m)
    b.road("seohyeon-tunnel", [Straight(0.3 * r.tunnel_length_m)] + curve(*bend)
           + [Straight(0.7 * r.tunnel_length_m - curve_length_m(*bend))],
           r.tunnel_speed_mps, 2, 0, zone="tunnel", labels=("tunnel",))
    c6 = b.road("techno-3", [Straight(250.0)] + _intersection(-90.0) + [Straight(300.0)], r.city_speed_mps, 2, 0, zone="urban")
    b.stop(c6 + 220.0, 0.5 * r.light_dwell_s)
    b.road("techno-4", _intersection(90.0) + [Straight(250.0)], r.city_speed_mps, 1, 0, zone="urban")
    for s, g in ((300, 0.0), (500, 0.03), (1200, 0.03), (1500, 0.0), (c1, 0.0), (c1 + 200, -0.025), (c3 + 300, -0.025), (c3 + 450, 0.0)):
        b.grade(float(s), g)
    return Route((b.build(dwell_s=10.0),), scripted_bursts=((0, c3 + 100.0, r.glass_tower_peak_m),))


URBAN_GNSS = dict(
    multipath_rate_per_min=30.0,  # bursts nearly back to back: the canyon is the hard part of this drive
    multipath_min_s=12.0,
    multipath_max_s=28.0,
    multipath_peak_min_m=8.0,
    multipath_peak_max_m=16.0,
    urban_fixed_dwell_s=15.0,
)


# --------------------------------------------------------------------------- tunnel-1km
@dataclass(frozen=True)
class TunnelRoute:
    speed_mps: float = kph(80.0)
    tunnel_length_m: float = 1000.0
    tunnel_grade: float = 0.04  # down at this grade, then up again
    open_before_m: float = 6800.0  # ~5 min at 80 km/h before the portal
    open_after_m: float = 1500.0


def build_tunnel(r: TunnelRoute, p: SimParams) -> Route:
    b = LegBuilder(yaw0_rad=math.radians(30.0), height0_m=p.origin_height_m)
    L = r.open_before_m
    bend1, bend2 = (-35.0, 900.0, 120.0), (40.0, 1200.0, 120.0)
    b.road("approach", [Straight(0.25 * L)] + curve(*bend1) + [Straight(0.35 * L)] + curve(*bend2)
           + [Straight(0.4 * L - curve_length_m(*bend1) - curve_length_m(*bend2))], r.speed_mps, 2, 0)
    bend = (-15.0, 1500.0, 100.0)  # a right-hand bend in the middle of the tunnel
    t0 = b.road("tunnel", [Straight(0.5 * (r.tunnel_length_m - curve_length_m(*bend)))] + curve(*bend)
                + [Straight(0.5 * (r.tunnel_length_m - curve_length_m(*bend)))], r.speed_mps, 2, 0, zone="tunnel", labels=("tunnel",))
    b.road("exit", [Straight(r.open_after_m)], r.speed_mps, 2, 0)
    vc = 120.0  # vertical-curve length: grade changes by 4 % over this
    tl = r.tunnel_length_m
    for s, g in ((t0 - vc, 0.0), (t0, -r.tunnel_grade), (t0 + tl / 2 - vc, -r.tunnel_grade), (t0 + tl / 2 + vc, r.tunnel_grade),
                 (t0 + tl, r.tunnel_grade), (t0 + tl + vc, 0.0)):
        b.grade(float(s), g)
    return Route((b.build(dwell_s=10.0),))


# --------------------------------------------------------------------------- hills
@dataclass(frozen=True)
class HillsRoute:
    speed_mps: float = kph(70.0)
    max_grade: float = 0.08
    vertical_curve_m: float = 180.0  # length over which the grade swings between extremes


def build_hills(r: HillsRoute, p: SimParams) -> Route:
    b = LegBuilder(yaw0_rad=math.radians(-20.0), height0_m=p.origin_height_m)
    s0 = b.road("hill-road", [Straight(800.0)] + curve(45.0, 300.0, 60.0) + [Straight(1200.0)] + curve(-70.0, 250.0, 60.0)
                + [Straight(1000.0)] + curve(50.0, 350.0, 60.0) + [Straight(1400.0)], r.speed_mps, 1, 0)
    total = b.s_m - s0
    g, vc = r.max_grade, r.vertical_curve_m
    # rolling profile: climb, crest, descent, sag, ... at up to max_grade; a stop on the steep climb
    pattern = [(300, 0.0), (300 + vc, g), (900, g), (900 + vc, -0.75 * g), (1500, -0.75 * g), (1500 + vc, 0.5 * g),
               (2000, 0.5 * g), (2000 + vc, -g), (2500, -g), (2500 + vc, 0.6 * g), (3200, 0.6 * g), (3200 + vc, -0.4 * g),
               (3800, -0.4 * g), (3800 + vc, 0.0)]
    for s, grade in pattern:
        if s < total:
            b.grade(float(s0 + s), grade)
    b.stop(s0 + 700.0, 20.0)  # at rest on the climb at max grade
    b.stop(s0 + 4300.0, 20.0)  # at rest on level road
    return Route((b.build(dwell_s=10.0),))


# --------------------------------------------------------------------------- parking
@dataclass(frozen=True)
class ParkingRoute:
    street_speed_mps: float = kph(30.0)
    aisle_speed_mps: float = kph(12.0)
    reverse_speed_mps: float = kph(5.0)
    bay_radius_m: float = 6.0
    parked_s: float = 150.0  # the long standstill
    street_m: float = 350.0


def build_parking(r: ParkingRoute, p: SimParams) -> Route:
    lead = LegBuilder(yaw0_rad=0.0, height0_m=p.origin_height_m)
    lead.road("street", [Straight(r.street_m)], r.street_speed_mps, 2, 0)
    lead.road("lot-entry", _intersection(90.0), r.aisle_speed_mps, 1, 0)
    lead.road("aisle-1", [Straight(60.0)] + curve(-90.0, 8.0, 3.0) + [Straight(40.0)], r.aisle_speed_mps, 1, 0)
    leg1 = lead.build(dwell_s=3.0)
    # back into a bay on the right: the rear swings right, i.e. the path (in travel direction) turns left
    rev = LegBuilder(*_after(leg1, reverse=True))
    rev.road("bay", curve(90.0, r.bay_radius_m, 0.5) + [Straight(4.0)], r.reverse_speed_mps, 1, 0)
    leg2 = rev.build(direction=-1, dwell_s=r.parked_s)
    out = LegBuilder(*_after(leg2, reverse=True))
    out.road("bay-exit", [Straight(4.0)] + curve(-90.0, r.bay_radius_m, 0.5), r.reverse_speed_mps * 2, 1, 0)
    out.road("aisle-2", [Straight(80.0)] + _intersection(-90.0) + [Straight(30.0)], r.aisle_speed_mps, 1, 0)
    out.road("street-out", [Straight(300.0)], r.street_speed_mps, 2, 0)
    return Route((leg1, leg2, out.build(dwell_s=10.0)))


# --------------------------------------------------------------------------- tunnel-2km
@dataclass(frozen=True)
class LongTunnelRoute:
    approach_speed_mps: float = kph(70.0)
    tunnel_speed_mps: float = kph(50.0)  # a city tunnel's limit (40-60 km/h)
    tunnel_length_m: float = 2500.0
    bend_deg: float = 50.0  # a left-hand bend in the middle of the tunnel
    bend_radius_m: float = 700.0
    portal_m: float = 300.0  # urban-like GNSS (float/single, multipath) this far before and after each portal
    portal_peak_m: float = 6.0  # one scripted reflection burst at each portal every seed gets (0 = off)
    open_before_m: float = 5200.0  # ~4.5 min at 70 km/h before the portal zone
    open_after_m: float = 1500.0


def build_long_tunnel(r: LongTunnelRoute, p: SimParams) -> Route:
    b = LegBuilder(yaw0_rad=math.radians(-60.0), height0_m=p.origin_height_m)
    L = r.open_before_m
    bend1, bend2 = (30.0, 800.0, 100.0), (-45.0, 600.0, 100.0)
    b.road("riverside-ro", [Straight(0.3 * L)] + curve(*bend1) + [Straight(0.4 * L)] + curve(*bend2)
           + [Straight(0.3 * L - curve_length_m(*bend1) - curve_length_m(*bend2))], r.approach_speed_mps, 3, 1)
    p0 = b.road("portal-in", [Straight(r.portal_m)], r.tunnel_speed_mps, 2, 0, zone="urban")
    bend = (r.bend_deg, r.bend_radius_m, 80.0)
    half = 0.5 * (r.tunnel_length_m - curve_length_m(*bend))
    t0 = b.road("mountain-tunnel", [Straight(half)] + curve(*bend) + [Straight(half)], r.tunnel_speed_mps, 2, 0,
                zone="tunnel", labels=("tunnel",))
    b.road("portal-out", [Straight(r.portal_m)], r.tunnel_speed_mps, 2, 0, zone="urban")
    b.road("exit-ro", [Straight(r.open_after_m)], r.approach_speed_mps, 2, 0)
    tl = r.tunnel_length_m
    for s, g in ((t0 - 200.0, 0.0), (t0 + 100.0, 0.02), (t0 + tl - 100.0, 0.02), (t0 + tl + 200.0, 0.0)):
        b.grade(float(s), g)
    # reflections off the portal walls and the slope above them: one on the way in, one just after the exit
    return Route((b.build(dwell_s=10.0),),
                 scripted_bursts=((0, p0 + 20.0, r.portal_peak_m), (0, t0 + tl + 40.0, r.portal_peak_m)))


PORTAL_GNSS = dict(
    urban_fixed_dwell_s=6.0,  # near the portals fixed is rare: float and single most of the time
    urban_float_dwell_s=10.0,
    urban_single_dwell_s=6.0,
    multipath_rate_per_min=4.0,
    multipath_peak_min_m=2.0,
    multipath_peak_max_m=8.0,
)


# --------------------------------------------------------------------------- deep-urban
@dataclass(frozen=True)
class DeepUrbanRoute:
    city_speed_mps: float = kph(40.0)
    underground_speed_mps: float = kph(30.0)
    block_m: float = 220.0  # between lights
    light_dwell_s: float = 20.0
    queue_stops: int = 3  # creeping in a queue before every other light
    queue_gap_m: float = 8.0
    queue_dwell_s: float = 4.0
    underground_before_m: float = 160.0  # each 40 s outage: straight, an 80 deg turn, straight, all underground
    underground_turn_deg: float = 80.0
    underground_radius_m: float = 30.0
    underground_after_m: float = 100.0
    open_start_m: float = 500.0  # a wider avenue at the start (about 1 min of open sky)


def build_deep_urban(r: DeepUrbanRoute, p: SimParams) -> Route:
    b = LegBuilder(yaw0_rad=math.radians(0.0), height0_m=p.origin_height_m)
    b.road("avenue", [Straight(r.open_start_m)], r.city_speed_mps, 3, 1)
    turns = (90.0, -90.0, 0.0, 90.0, 0.0, -90.0, 90.0, 0.0)

    def block(name: str, turn_deg: float, queue: bool) -> None:
        s0 = b.road(name, [Straight(r.block_m)], r.city_speed_mps, 2, 0, zone="urban")
        if queue:
            for i in range(r.queue_stops):
                b.stop(s0 + r.block_m - 40.0 - (r.queue_stops - i) * r.queue_gap_m, r.queue_dwell_s)
        b.stop(s0 + r.block_m - 5.0, r.light_dwell_s)
        if turn_deg:
            b.road(f"{name}-turn", _intersection(turn_deg), r.city_speed_mps, 1, 0, zone="urban")

    def underground(name: str, turn_deg: float) -> None:
        b.road(name, [Straight(r.underground_before_m)] + curve(turn_deg, r.underground_radius_m, 10.0)
               + [Straight(r.underground_after_m)], r.underground_speed_mps, 2, 0, zone="tunnel", labels=("tunnel",))

    for k, turn in enumerate(turns[:4]):
        block(f"canyon-{k + 1}", turn, queue=k % 2 == 0)
    underground("underpass-1", r.underground_turn_deg)
    for k, turn in enumerate(turns[4:]):
        block(f"canyon-{k + 5}", turn, queue=k % 2 == 1)
    underground("underpass-2", -r.underground_turn_deg)
    b.road("canyon-9", [Straight(r.block_m)], r.city_speed_mps, 2, 0, zone="urban")
    return Route((b.build(dwell_s=10.0),))


DEEP_URBAN_GNSS = dict(
    multipath_rate_per_min=8.0,  # a reflection burst every few seconds of canyon, mostly still claiming RTK fixed
    multipath_min_s=5.0,
    multipath_max_s=18.0,
    multipath_peak_min_m=3.0,
    multipath_peak_max_m=15.0,
    multipath_fooled_prob=0.7,
    urban_fixed_dwell_s=10.0,
    urban_float_dwell_s=12.0,
    urban_single_dwell_s=10.0,
)


# --------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    route_defaults: object
    build: Callable[[object, SimParams], Route]
    lat_deg: float = PANGYO_LAT_DEG
    lon_deg: float = PANGYO_LON_DEG
    gnss: dict = field(default_factory=dict)


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset("open-highway", "Paper's highway test: open-sky RTK fixed, long gentle curves at 100-110 km/h, "
               "two overpasses and a 200 m tunnel, ~10 min.", HighwayRoute(), build_highway, HIGHWAY_LAT_DEG, HIGHWAY_LON_DEG),
        Preset("urban-canyon", "Paper's Pangyo test: 5 min open arterial (roundabout, lights), then a downtown canyon with "
               "multipath that fools the receiver, float/single, stop-and-go and a 500 m tunnel, ~11 min.",
               UrbanRoute(), build_urban, gnss=URBAN_GNSS),
        Preset("tunnel-1km", "5 min open-sky at 80 km/h, then a 1 km curved tunnel going down 4 % and up 4 %, ~7.5 min.",
               TunnelRoute(), build_tunnel),
        Preset("hills", "Rolling grades and crests up to 8 %, stops on a steep climb and on the level, ~6 min.",
               HillsRoute(), build_hills),
        Preset("parking", "Street, parking aisle, reverse into a bay, 2.5 min parked, drive out; low speed, ~6 min.",
               ParkingRoute(), build_parking),
        Preset("tunnel-2km", "4.5 min open road at 70 km/h, then a 2.5 km city tunnel at 50 km/h with a 50 deg bend, "
               "float/single fixes and reflections near both portals, 1.5 km after it, ~11 min.",
               LongTunnelRoute(), build_long_tunnel, gnss=PORTAL_GNSS),
        Preset("deep-urban", "1 min avenue, then a dense downtown: stop-and-go at every light, reflection bursts that "
               "mostly still claim RTK fixed, two 40 s underground stretches with an 80 deg turn inside, ~10 min.",
               DeepUrbanRoute(), build_deep_urban, gnss=DEEP_URBAN_GNSS),
    )
}
SUITE = "suite"
SUITE_DESCRIPTION = "All of the above: one subfolder per preset."


def preset_params(name: str) -> SimParams:
    """The preset's default parameters (before overrides and draws)."""
    preset = PRESETS[name]
    return replace(SimParams(origin_lat_deg=preset.lat_deg, origin_lon_deg=preset.lon_deg,
                             gnss=replace(GnssParams(), **preset.gnss)), route=preset.route_defaults)

"""Low-cost GNSS receiver model: fix types, correlated errors, multipath that lies, outages.

Per epoch (true instants ``k / rate_hz``, stamped ``+ latency_s``):

1. *Outages*: inside a ``tunnel`` or ``underpass`` zone there is no row at
   all, and none for ``reacquire_first_fix_s`` after leaving it. Each outage
   interval is [zone entry, first fix] (the ``outage`` segments).
2. *Solution type* (what the receiver really computes): RTK fixed in open
   sky (with rare short float dips, Poisson); in ``urban`` zones a Markov
   chain over fixed / float / single with mean dwell times; after an
   outage: single for ``reacquire_single_s``, then float, then fixed.
3. *Error* = a first-order Gauss-Markov process per axis (north, east, up)
   for the current solution type (std ``*_std_m``, time constant
   ``*_tau_s``): errors are time-correlated, and jump when the type changes.
4. *Multipath bursts* (urban zones only; Poisson, non-overlapping): a bias
   of ``peak`` metres, mostly ACROSS the road (reflections off the building
   rows), ramping in and out over ``multipath_ramp_s``. With probability
   ``multipath_fooled_prob`` the receiver still claims RTK fixed with
   ``multipath_fooled_std_m``; otherwise it reports float (or worse) with
   its usual, far too small, std.
5. *Reported std*: per axis, the nominal std of the reported type times a
   slowly varying log-normal factor; ``h_std_m = hypot(std_north_m, std_east_m)``.

Receivers without RTK (``solution`` "dgps" or "single", see
:mod:`rtkdr.sim.profiles`) run the same chain with its states mapped down
(fixed and float -> DGPS, or everything -> single); their errors may grow in
urban zones (``urban_error_factor``) and carry a *sideways bias*, a
Gauss-Markov process across the road (``side_bias_*``), as in a street
canyon where the error stays on one side for tens of seconds. Their reported
std may under-report (``urban_report_std_factor``) or come from HDOP alone
(``std_from_hdop_m``). Every added mechanism draws from its own stream and is
off by default, so the RTK default is byte-identical to what it was.

The antenna is at the reference point (rear-axle centre).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.sim.geodesy import LocalGrid
from rtkdr.sim.params import SimParams, rng_for
from rtkdr.sim.profile import Motion
from rtkdr.sim.sensors import Table, sample_times
from rtkdr.sim.trajectory import Leg, leg_time_span, time_at_s, truth_at

# NMEA GGA quality codes (docs/drive_format.md)
FIX_SINGLE = 1
FIX_DGPS = 2
FIX_RTK_FIXED = 4
FIX_RTK_FLOAT = 5
# solution-type ranking, best first, for "the worse of two"
_RANK = {FIX_RTK_FIXED: 0, FIX_RTK_FLOAT: 1, FIX_DGPS: 2, FIX_SINGLE: 3}
SOLUTIONS = ("rtk", "dgps", "single")
# what each solution mode reports for the chain's (fixed, float, single) states
_MAP_DOWN = {"rtk": {}, "dgps": {FIX_RTK_FIXED: FIX_DGPS, FIX_RTK_FLOAT: FIX_DGPS},
             "single": {FIX_RTK_FIXED: FIX_SINGLE, FIX_RTK_FLOAT: FIX_SINGLE}}
# best type a mode claims while fooled; the type a burst it notices degrades to
_BEST = {"rtk": FIX_RTK_FIXED, "dgps": FIX_DGPS, "single": FIX_SINGLE}
_NOTICED = {"rtk": FIX_RTK_FLOAT, "dgps": FIX_SINGLE, "single": FIX_SINGLE}
# urban Markov chain: where a state goes when it is left (probabilities)
_URBAN_NEXT = {
    FIX_RTK_FIXED: ((FIX_RTK_FLOAT, 0.7), (FIX_SINGLE, 0.3)),
    FIX_RTK_FLOAT: ((FIX_RTK_FIXED, 0.6), (FIX_SINGLE, 0.4)),
    FIX_SINGLE: ((FIX_RTK_FLOAT, 0.7), (FIX_RTK_FIXED, 0.3)),
}
OUTAGE_ZONES = ("tunnel", "underpass")
REPORT_JITTER_TAU_S = 10.0  # correlation time of the reported-std factor
MULTIPATH_ACROSS_SPREAD_DEG = 20.0  # bias direction: across the road +/- this (1-sigma)
MULTIPATH_UP_FRACTION = 0.3  # vertical bias = this * peak (random sign)
COURSE_MIN_SPEED_MPS = 0.5  # below this the receiver gives no course
SATS_OPEN, SATS_URBAN, SATS_SPREAD = 22, 11, 2.0  # typical satellites used; 1-sigma spread
HDOP_TIMES_SATS = 14.0  # crude geometry: hdop ~ this / num_sv


@dataclass(frozen=True)
class Burst:
    """One multipath burst: [t_start_s, t_end_s] relative true time, bias peak [m] (grid e/n, up)."""

    t_start_s: float
    t_end_s: float
    peak_m: float
    east_m: float
    north_m: float
    up_m: float
    fooled: bool


@dataclass(frozen=True)
class GnssTruth:
    """What the receiver model did: zone intervals, outages, bursts (relative true times)."""

    zone_intervals: tuple[tuple[float, float, str], ...]
    outages: tuple[tuple[float, float], ...]
    bursts: tuple[Burst, ...]


def zone_intervals(legs: list[Leg], motion: Motion) -> list[tuple[float, float, str]]:
    """(t_start, t_end, kind) of every zone, from the exact motion; a zone at a leg's end keeps its dwell."""
    out = []
    for k, leg in enumerate(legs):
        t_leg0, t_leg1 = leg_time_span(motion, k)
        for z in leg.zones:
            t0 = t_leg0 if z.s0_m <= 0 else time_at_s(legs, motion, k, z.s0_m)
            t1 = t_leg1 if z.s1_m >= leg.path.length_m else time_at_s(legs, motion, k, z.s1_m)
            if t1 > t0:
                out.append((t0, t1, z.kind))
    return out


def gauss_markov(rng: np.random.Generator, n: int, dt_s: float, std: float, tau_s: float) -> np.ndarray:
    """Stationary first-order Gauss-Markov samples (n,): std ``std``, correlation time ``tau_s``."""
    phi = math.exp(-dt_s / tau_s) if tau_s > 0 else 0.0
    w = rng.standard_normal(n) * std * math.sqrt(1.0 - phi * phi)
    x = np.empty(n)
    prev = rng.standard_normal() * std
    for i in range(n):  # a recursion; n is the number of GNSS epochs (<= 10 Hz), cheap
        prev = phi * prev + w[i]
        x[i] = prev
    return x


def _worse(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    rank = np.vectorize(_RANK.get)
    return np.where(rank(a) >= rank(b), a, b)


def simulate_gnss(p: SimParams, seed: int, legs: list[Leg], motion: Motion, grid: LocalGrid,
                  scripted_bursts: tuple[tuple[float, float, float], ...] = ()) -> tuple[Table, GnssTruth]:
    """gnss.csv and what happened. ``scripted_bursts``: (leg, s_m, peak_m) bursts a preset insists on."""
    g = p.gnss
    rng = rng_for(seed, "gnss")
    dt = 1.0 / g.rate_hz
    t = sample_times(motion.t_end_s, g.rate_hz)
    n = len(t)
    tr = truth_at(legs, motion, t)
    zones = zone_intervals(legs, motion)

    kind = np.full(n, "open", dtype=object)
    for t0, t1, k in zones:
        kind[(t >= t0) & (t < t1)] = k

    # 1. outages
    outages: list[tuple[float, float]] = []
    for t0, t1, k in zones:
        if k in OUTAGE_ZONES:
            outages.append((t0, t1 + g.reacquire_first_fix_s))
    outages = _merge(outages)
    present = np.ones(n, dtype=bool)
    for t0, t1 in outages:
        present &= ~((t >= t0) & (t < t1))

    # 2. solution type
    state = np.full(n, FIX_RTK_FIXED)
    urban = kind == "urban"
    current = FIX_RTK_FIXED
    leave_u = rng.random(n)
    pick_u = rng.random(n)
    dwell = {FIX_RTK_FIXED: g.urban_fixed_dwell_s, FIX_RTK_FLOAT: g.urban_float_dwell_s, FIX_SINGLE: g.urban_single_dwell_s}
    for i in range(n):  # Markov chain at the epoch rate (<= 10 Hz)
        if not urban[i]:
            current = FIX_RTK_FIXED
            continue
        if leave_u[i] < dt / dwell[current]:
            acc = 0.0
            for nxt, prob in _URBAN_NEXT[current]:
                acc += prob
                if pick_u[i] < acc:
                    current = nxt
                    break
        state[i] = current
    # open-sky float dips
    open_mask = kind == "open"
    t_dip = 0.0
    while g.open_float_rate_per_min > 0:
        t_dip += rng.exponential(60.0 / g.open_float_rate_per_min)
        if t_dip >= motion.t_end_s:
            break
        dur = rng.uniform(g.open_float_min_s, g.open_float_max_s)
        state[(t >= t_dip) & (t < t_dip + dur) & open_mask] = FIX_RTK_FLOAT
        t_dip += dur
    # reacquisition after each outage
    for t0, t1 in outages:
        long = (t1 - t0) >= g.short_outage_s
        float_s = g.reacquire_float_s if long else g.reacquire_float_short_s
        single_s = g.reacquire_single_s if long else 0.0
        reacq = np.full(n, FIX_RTK_FIXED)
        reacq[(t >= t1) & (t < t1 + single_s)] = FIX_SINGLE
        reacq[(t >= t1 + single_s) & (t < t1 + single_s + float_s)] = FIX_RTK_FLOAT
        state = _worse(state, reacq)
    for high, low in _MAP_DOWN[g.solution].items():
        state[state == high] = low

    # 3. correlated errors per solution type
    err = {axis: np.zeros(n) for axis in ("e", "n", "u")}
    for fix, std, tau in ((FIX_RTK_FIXED, g.fixed_std_m, g.fixed_tau_s), (FIX_RTK_FLOAT, g.float_std_m, g.float_tau_s),
                          (FIX_SINGLE, g.single_std_m, g.single_tau_s)):
        sel = state == fix
        for axis in ("e", "n", "u"):
            scale = g.up_std_factor if axis == "u" else 1.0
            process = gauss_markov(rng, n, dt, std * scale, tau)
            err[axis][sel] = process[sel]
    if g.solution == "dgps":  # own stream: the RTK streams above stay as they were
        rng_dgps = rng_for(seed, "gnss-dgps")
        sel = state == FIX_DGPS
        for axis in ("e", "n", "u"):
            scale = g.up_std_factor if axis == "u" else 1.0
            err[axis][sel] = gauss_markov(rng_dgps, n, dt, g.dgps_std_m * scale, g.dgps_tau_s)[sel]
    if g.urban_error_factor != 1.0:
        for axis in ("e", "n", "u"):
            err[axis] = np.where(urban, err[axis] * g.urban_error_factor, err[axis])
    side_m = _side_bias(g, seed, n, dt, urban)
    if side_m is not None:
        # left of the direction of travel: grid yaw + 90 deg (a reversing car's canyon is the same street)
        err["e"] += -np.sin(tr.yaw_rad) * side_m
        err["n"] += np.cos(tr.yaw_rad) * side_m

    # 4. multipath bursts
    bursts = _draw_bursts(rng, g, zones, tr, t, legs, motion, scripted_bursts)
    if g.multipath_open_rate_per_min > 0:
        opened = _draw_open_bursts(rng_for(seed, "gnss-open-bursts"), g, zones, tr, t, bursts)
        bursts = sorted(bursts + opened, key=lambda b: b.t_start_s)
    reported = state.copy()
    claimed_std = np.full(n, np.nan)
    for b in bursts:
        env = _envelope(t, b.t_start_s, b.t_end_s, g.multipath_ramp_s)
        err["e"] += env * b.east_m
        err["n"] += env * b.north_m
        err["u"] += env * b.up_m
        inside = (t >= b.t_start_s) & (t < b.t_end_s)
        if b.fooled:
            reported[inside] = _BEST[g.solution]
            if g.solution == "rtk":  # an RTK receiver that lies claims a centimetre std too
                claimed_std[inside] = g.multipath_fooled_std_m
        else:
            reported[inside] = _worse(state[inside], np.full(inside.sum(), _NOTICED[g.solution]))

    # 5. reported std
    nominal = np.select([reported == FIX_RTK_FIXED, reported == FIX_RTK_FLOAT, reported == FIX_DGPS],
                        [g.fixed_std_m, g.float_std_m, g.dgps_std_m], g.single_std_m)
    if g.report_std_factor != 1.0 or g.urban_report_std_factor != 1.0:
        nominal = nominal * g.report_std_factor * np.where(urban, g.urban_report_std_factor, 1.0)
    nominal = np.where(np.isnan(claimed_std), nominal, claimed_std / math.sqrt(2.0))
    jit_n = np.exp(gauss_markov(rng, n, dt, g.report_jitter, REPORT_JITTER_TAU_S))
    jit_e = np.exp(gauss_markov(rng, n, dt, g.report_jitter, REPORT_JITTER_TAU_S))
    std_n, std_e = nominal * jit_n, nominal * jit_e

    lat, lon = grid.to_latlon(tr.east_m + err["e"], tr.north_m + err["n"])
    travel_yaw = tr.yaw_rad + np.where(tr.speed_mps < 0, math.pi, 0.0)
    course = grid.compass_deg(travel_yaw, lat, lon)
    speed = np.abs(np.abs(tr.speed_mps) * np.cos(tr.pitch_rad) + rng.standard_normal(n) * g.speed_noise_mps)
    sats = np.where(urban, SATS_URBAN, SATS_OPEN) + np.round(rng.standard_normal(n) * SATS_SPREAD)
    if g.sats_tau_s > 0:  # satellites rise, set and get blocked over tens of seconds, not epoch by epoch
        spread = gauss_markov(rng_for(seed, "gnss-sats"), n, dt, SATS_SPREAD, g.sats_tau_s)
        sats = np.where(urban, SATS_URBAN, SATS_OPEN) + np.round(spread)
    sats = np.clip(sats - np.where(state == FIX_SINGLE, 3, 0), 5, 40).astype(int)

    cols = {
        "t_s": p.start_unix_s + t + g.latency_s,
        "lat_deg": lat,
        "lon_deg": lon,
        "height_m": tr.up_m + err["u"],
        "fix": reported.astype(int),
    }
    fmts = {"t_s": "%.6f", "lat_deg": "%.10f", "lon_deg": "%.10f", "height_m": "%.4f", "fix": "%d"}
    hdop = np.round(HDOP_TIMES_SATS / sats, 2)
    if g.std_from_hdop_m > 0:  # no error model behind it: hdop times a nominal range error, whatever the multipath
        std_n = std_e = hdop * g.std_from_hdop_m / math.sqrt(2.0)
    if g.has_std:
        cols.update({"h_std_m": np.hypot(std_n, std_e), "std_north_m": std_n, "std_east_m": std_e})
        fmts.update({"h_std_m": "%.4f", "std_north_m": "%.4f", "std_east_m": "%.4f"})
    cols.update({
        "num_sv": sats,
        "hdop": hdop,
        "speed_mps": speed,
        "course_deg": np.where(speed >= COURSE_MIN_SPEED_MPS, course, np.nan),
    })
    fmts.update({"num_sv": "%d", "hdop": "%.2f", "speed_mps": "%.3f", "course_deg": "%.2f"})
    cols = {k: v[present] for k, v in cols.items()}
    return Table("gnss.csv", cols, fmts), GnssTruth(tuple(zones), tuple(outages), tuple(bursts))


def _side_bias(g, seed: int, n: int, dt: float, urban: np.ndarray) -> np.ndarray | None:
    """Across-road bias [m] per epoch (left positive), or None when it is off.

    One unit Gauss-Markov process scaled by the zone's std, so the bias keeps
    its side across a zone boundary and only its size changes.
    """
    if g.side_bias_open_m <= 0 and g.side_bias_urban_m <= 0:
        return None
    unit = gauss_markov(rng_for(seed, "gnss-side-bias"), n, dt, 1.0, g.side_bias_tau_s)
    return unit * np.where(urban, g.side_bias_urban_m, g.side_bias_open_m)


def _draw_open_bursts(rng: np.random.Generator, g, zones, tr, t, existing: list[Burst]) -> list[Burst]:
    """Poisson bursts in open-sky zones (trucks, sound walls): same law as urban ones, never overlapping them."""
    out: list[Burst] = []
    taken = list(existing)
    for z0, z1, kind in zones:
        if kind != "open":
            continue
        cursor = z0
        while True:
            cursor += rng.exponential(60.0 / g.multipath_open_rate_per_min)
            dur = rng.uniform(g.multipath_min_s, g.multipath_max_s)
            peak = rng.uniform(g.multipath_peak_min_m, g.multipath_peak_max_m)
            for b in taken:
                if cursor < b.t_end_s and b.t_start_s < cursor + dur:
                    cursor = b.t_end_s
            dur = min(dur, z1 - cursor)
            if dur < g.multipath_min_s:
                break
            burst = _burst(rng, g, tr, t, cursor, dur, peak)
            out.append(burst)
            taken.append(burst)
            cursor += dur
    return out


def _merge(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _envelope(t: np.ndarray, t0: float, t1: float, ramp_s: float) -> np.ndarray:
    """Trapezoid 0 -> 1 -> 0 over [t0, t1] with ``ramp_s`` ramps (shorter if the burst is short)."""
    ramp = max(min(ramp_s, 0.5 * (t1 - t0)), 1e-9)
    return np.clip(np.minimum(t - t0, t1 - t) / ramp, 0.0, 1.0)


def _burst(rng: np.random.Generator, g, tr, t: np.ndarray, t0: float, dur: float, peak: float) -> Burst:
    """One burst starting at ``t0``: bias across the road at its start, random side, maybe fooling the receiver."""
    i = int(np.clip(np.searchsorted(t, t0), 0, len(t) - 1))
    across = tr.yaw_rad[i] + math.pi / 2 + math.radians(MULTIPATH_ACROSS_SPREAD_DEG) * rng.standard_normal()
    side = 1.0 if rng.random() < 0.5 else -1.0
    up_sign = 1.0 if rng.random() < 0.5 else -1.0
    return Burst(t0, t0 + dur, peak, side * peak * math.cos(across), side * peak * math.sin(across),
                 up_sign * MULTIPATH_UP_FRACTION * peak, bool(rng.random() < g.multipath_fooled_prob))


def _draw_bursts(rng: np.random.Generator, g, zones, tr, t, legs, motion, scripted) -> list[Burst]:
    """Poisson bursts inside urban zones (non-overlapping), plus the preset's scripted ones."""
    bursts: list[Burst] = []

    def make(t0: float, dur: float, peak: float) -> Burst:
        return _burst(rng, g, tr, t, t0, dur, peak)

    for leg, s_m, peak in scripted:
        if peak <= 0:  # a preset's scripted burst switched off
            continue
        t0 = time_at_s(legs, motion, int(leg), float(s_m))
        bursts.append(make(t0, g.multipath_max_s, float(peak)))
    if g.multipath_rate_per_min > 0:
        for z0, z1, kind in zones:
            if kind != "urban":
                continue
            cursor = z0
            while True:
                cursor += rng.exponential(60.0 / g.multipath_rate_per_min)
                dur = rng.uniform(g.multipath_min_s, g.multipath_max_s)
                peak = rng.uniform(g.multipath_peak_min_m, g.multipath_peak_max_m)
                # a burst may not overlap another (a scripted one): start after it
                for b in bursts:
                    if cursor < b.t_end_s and b.t_start_s < cursor + dur:
                        cursor = b.t_end_s
                dur = min(dur, z1 - cursor)  # the zone's end cuts the last burst short
                if dur < g.multipath_min_s:
                    break
                bursts.append(make(cursor, dur, peak))
                cursor += dur
    return sorted(bursts, key=lambda b: b.t_start_s)

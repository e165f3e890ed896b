"""The drive's clocks: each stream's time scale (seconds, or stamps that look like ms / us), the streams' time
overlap, and the offset between the GNSS and the bus clocks (cross-correlation of the speeds)."""

from __future__ import annotations

import math

import numpy as np

from rtkdr.check.report import Check, Confidence, Finding, TomlLine, Verdict
from rtkdr.check.signals import GRID_HZ, Chords, GnssArrays, common_grid, on_grid, smooth, vehicle_speed

STREAM_FILES = {"gnss": "gnss.csv", "wheels": "wheels.csv", "yaw_rate": "yaw_rate.csv", "imu": "imu.csv"}
CLOCK_SCALES = ((1e3, "milliseconds"), (1e6, "microseconds"))
CLOCK_MATCH = 0.3  # a span this close (relative, in log terms ~ x1.35) to 1000 x the others' is a ms clock
MIN_OVERLAP = 0.5  # a stream overlapping the GNSS for less than this share of the shorter span is a finding
MAX_LAG_S = 5.0
LAG_OK_S = 0.3  # the estimator learns a GNSS latency this small by itself
LATENCY_KEY_MAX_S = 1.0  # the range of [vehicle] *_latency_s (rtkdr.core.ranges)


def spans(drive) -> dict[str, tuple[float, float, int]]:
    """Stream -> (first t_s, last t_s, samples) for the streams present."""
    out = {}
    for name in STREAM_FILES:
        s = getattr(drive, name)
        if s:
            out[name] = (float(s[0].t_s), float(s[-1].t_s), len(s))
    return out


def clock_check(drive) -> Finding:
    """A stream whose span is ~1000 (1e6) x the others' is stamped in ms (us): its samples and the others' cannot
    be one clock. Needs two streams."""
    sp = spans(drive)
    numbers = {f"{k}_span_s": v[1] - v[0] for k, v in sp.items()}
    evidence = ", ".join(f"{STREAM_FILES[k]} {v[1] - v[0]:.6g} ({v[2]} samples)" for k, v in sp.items())
    if len(sp) < 2:
        return Finding(check=Check.CLOCK, signal="t_s", verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="one stream: nothing to compare its clock with", evidence=evidence, numbers=numbers)
    odd = []
    for name, (t0, t1, _) in sp.items():
        others = [v[1] - v[0] for k, v in sp.items() if k != name and v[1] > v[0]]
        if not others or t1 <= t0:
            continue
        ref = float(np.median(others))
        for scale, unit in CLOCK_SCALES:
            if abs(math.log((t1 - t0) / ref / scale)) <= CLOCK_MATCH:
                odd.append((name, unit, (t1 - t0) / ref))
    if not odd:
        return Finding(check=Check.CLOCK, signal="t_s", verdict=Verdict.OK, confidence=Confidence.HIGH,
                       summary="every stream in seconds (spans agree)", evidence=f"spans {evidence}", numbers=numbers)
    names = ", ".join(f"{STREAM_FILES[n]} looks like {u} ({r:.4g} x the others' span)" for n, u, r in odd)
    return Finding(check=Check.CLOCK, signal=", ".join(STREAM_FILES[n] + " t_s" for n, _, _ in odd), verdict=Verdict.WRONG,
                   confidence=Confidence.HIGH, summary=names, evidence=f"spans {evidence}", numbers=numbers)


def overlap_check(drive) -> Finding:
    """Every stream's time span against the GNSS's: none at all is a clear finding (a file from another day)."""
    sp = spans(drive)
    if "gnss" not in sp or len(sp) < 2:
        return Finding(check=Check.OVERLAP, signal="t_s", verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="no GNSS, or nothing beside it", evidence=", ".join(STREAM_FILES[k] for k in sp) or "no streams")
    g0, g1, _ = sp["gnss"]
    numbers: dict[str, float] = {}
    worst: tuple[float, str, str] | None = None
    parts = []
    for name, (t0, t1, _) in sp.items():
        if name == "gnss":
            continue
        shorter = max(min(t1 - t0, g1 - g0), 1e-9)
        share = max(0.0, min(t1, g1) - max(t0, g0)) / shorter
        numbers[f"{name}_overlap_share"] = share
        gap = max(t0 - g1, g0 - t1, 0.0)
        text = f"{STREAM_FILES[name]} {100 * share:.0f} %" + (f" (apart by {gap:.6g} s = {gap / 86400:.3g} days)" if gap > 0 else "")
        parts.append(text)
        if worst is None or share < worst[0]:
            worst = (share, name, text)
    evidence = f"share of the shorter span shared with gnss.csv: {'; '.join(parts)}"
    assert worst is not None
    if worst[0] <= 0.0:
        return Finding(check=Check.OVERLAP, signal=f"gnss.csv / {STREAM_FILES[worst[1]]} t_s", verdict=Verdict.WRONG, confidence=Confidence.HIGH,
                       summary=f"{STREAM_FILES[worst[1]]} does not overlap gnss.csv in time", evidence=evidence, numbers=numbers)
    if worst[0] < MIN_OVERLAP:
        return Finding(check=Check.OVERLAP, signal=f"gnss.csv / {STREAM_FILES[worst[1]]} t_s", verdict=Verdict.SUSPECT, confidence=Confidence.HIGH,
                       summary=f"{STREAM_FILES[worst[1]]} overlaps gnss.csv for only {100 * worst[0]:.0f} %", evidence=evidence, numbers=numbers)
    return Finding(check=Check.OVERLAP, signal="t_s", verdict=Verdict.OK, confidence=Confidence.HIGH, summary="the streams overlap",
                   evidence=evidence, numbers=numbers)


def _gnss_speed(g: GnssArrays, ch: Chords) -> tuple[np.ndarray, np.ndarray]:
    """The receiver's speed where it gives one for most fixes, else the chord speeds: (t_s, speed_mps)."""
    ok = np.isfinite(g.speed_mps)
    if ok.mean() > 0.8:
        return g.t_s[ok], g.speed_mps[ok]
    return ch.t_mid_s, ch.speed_mps


def time_offset_check(drive, g: GnssArrays | None, ch: Chords) -> Finding:
    """The lag that best aligns the wheel speed with the GNSS speed: positive when the bus stamps are late."""
    signal = "wheels.csv t_s vs gnss.csv t_s"
    t, v, _ = vehicle_speed(drive)
    if g is None or len(t) < 50:
        return Finding(check=Check.TIME_OFFSET, signal=signal, verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="no GNSS or no wheel speed", evidence="nothing to correlate")
    tg, vg = _gnss_speed(g, ch)
    ok = np.isfinite(v)
    t, v = t[ok], np.abs(v[ok])
    grid = common_grid(tg, t)
    grid = grid[(grid >= grid[0] + MAX_LAG_S) & (grid <= grid[-1] - MAX_LAG_S)] if len(grid) else grid
    if len(grid) < 20 * GRID_HZ:
        return Finding(check=Check.TIME_OFFSET, signal=signal, verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="not decided: GNSS and wheels overlap too briefly", evidence=f"{len(grid) / GRID_HZ:.0f} s in common")
    a = on_grid(tg, vg, grid, max_gap_s=2.0)
    lags = np.arange(-MAX_LAG_S, MAX_LAG_S + 1e-9, 1.0 / GRID_HZ)
    wheel = smooth(np.interp(grid, t, v), int(GRID_HZ * 0.2))
    r = np.array([_corr(a, np.interp(grid + lag, grid, wheel, left=np.nan, right=np.nan)) for lag in lags])
    spread = float(np.nanstd(a))
    if not np.isfinite(r).any():
        return Finding(check=Check.TIME_OFFSET, signal=signal, verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="not decided", evidence="no correlation computable")
    k = int(np.nanargmax(r))
    lag = float(lags[k])
    if 0 < k < len(lags) - 1 and np.isfinite(r[k - 1]) and np.isfinite(r[k + 1]):
        den = r[k - 1] - 2 * r[k] + r[k + 1]
        if den < 0:
            lag += 0.5 * (r[k - 1] - r[k + 1]) / den / GRID_HZ
    side = float(np.nanmax(r[np.abs(lags - lags[k]) >= 1.0])) if (np.abs(lags - lags[k]) >= 1.0).any() else math.nan
    numbers = {"lag_s": lag, "r_peak": float(r[k]), "r_at_1s": side, "gnss_speed_std_mps": spread}
    evidence = f"speed cross-correlation peaks at {lag:+.2f} s (r {r[k]:.3f}; {r[k] - side:.3f} above 1 s away; GNSS speed std {spread:.1f} m/s)"
    interior = 0 < k < len(lags) - 1
    conf = Confidence.HIGH if r[k] >= 0.95 and spread >= 1.0 and interior and r[k] - side >= 0.002 else (
        Confidence.LOW if r[k] >= 0.8 and interior else Confidence.UNDECIDED)
    if conf == Confidence.UNDECIDED:
        return Finding(check=Check.TIME_OFFSET, signal=signal, verdict=Verdict.UNKNOWN, confidence=conf, summary="not decided",
                       evidence=evidence, numbers=numbers)
    if abs(lag) <= LAG_OK_S:
        return Finding(check=Check.TIME_OFFSET, signal=signal, verdict=Verdict.OK, confidence=conf,
                       summary=f"one clock (bus {lag:+.2f} s from GNSS: within what the run learns)", evidence=evidence, numbers=numbers)
    vehicle = drive.config.get("vehicle", {})
    lines = tuple(TomlLine(section="vehicle", key=key, value=round(float(vehicle.get(key, 0.0)) + lag, 3),
                           why=f"bus stamps {lag:+.2f} s from the GNSS clock (speed cross-correlation)")
                  for key in ("wheel_latency_s", "yaw_rate_latency_s") if key != "yaw_rate_latency_s" or drive.yaw_rate)
    if abs(lag) > LATENCY_KEY_MAX_S:
        return Finding(check=Check.TIME_OFFSET, signal=signal, verdict=Verdict.WRONG, confidence=conf,
                       summary=f"bus clock {lag:+.2f} s from the GNSS clock: more than a latency (the latency keys stop at 1 s)",
                       evidence=evidence, numbers=numbers)
    return Finding(check=Check.TIME_OFFSET, signal=signal, verdict=Verdict.INFO, confidence=conf,
                   summary=f"bus stamps {lag:+.2f} s from the GNSS clock", evidence=evidence, numbers=numbers, toml=lines)


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 50:
        return math.nan
    x, y = a[ok], b[ok]
    if np.std(x) == 0 or np.std(y) == 0:
        return math.nan
    return float(np.corrcoef(x, y)[0, 1])

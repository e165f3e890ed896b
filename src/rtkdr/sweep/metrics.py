"""An :class:`~rtkdr.eval.Evaluation` flattened into named float columns (the sweep table's metrics).

Names (all metres unless the name says otherwise; ``lat`` = lateral,
``lon`` = longitudinal i.e. along-track, ``hz`` = horizontal)::

    coverage, lat_{mean,rms,p68,p95,max}_m, lon_..._m, hz_..._m,
    within_1sigma, within_3sigma, max_step_m, max_step_excess_m,
    seg_<label>_coverage, seg_<label>_lat_..._m, seg_<label>_hz_..._m   (per segment label)
    drift_<label>_max_error_m, drift_<label>_pct                        (tunnel/outage; worst of that label)

for the fused track, the same prefixed ``rtk_`` for the RTK-only baseline, and
``cal_yaw_offset_dps``, ``cal_mount_pitch_deg``, ``cal_wheel_scale``: the
calibrations learned by the end of the drive.
"""

from __future__ import annotations

import math
import re

from rtkdr.eval.metrics import Evaluation, TrackMetrics

from rtkdr.core.units import RAD_TO_DEG as RAD2DEG  # noqa: E402
STATS: tuple[str, ...] = ("mean_m", "rms_m", "p68_m", "p95_m", "max_m")
COMPONENTS: tuple[tuple[str, str], ...] = (("lat", "lateral"), ("lon", "longitudinal"), ("hz", "horizontal"))
TRACK_METRICS: tuple[str, ...] = (
    ("coverage",)
    + tuple(f"{short}_{stat}" for short, _ in COMPONENTS for stat in STATS)
    + ("within_1sigma", "within_3sigma", "max_step_m", "max_step_excess_m")
)
"""The per-track metrics every evaluated drive has, in table order."""
CALIBRATION_METRICS: tuple[str, ...] = ("cal_yaw_offset_dps", "cal_mount_pitch_deg", "cal_wheel_scale")
RTK_PREFIX = "rtk_"
STATIC_METRICS: tuple[str, ...] = TRACK_METRICS + CALIBRATION_METRICS + tuple(RTK_PREFIX + m for m in TRACK_METRICS)
"""Every metric name that does not depend on the drive's segment labels."""
DYNAMIC_PATTERN = re.compile(r"^(rtk_)?(seg|drift)_[a-z0-9_]+$")
"""Names of per-segment metrics (which exist only for drives with such segments)."""


def slug(label: str) -> str:
    """A segment label as part of a column name: lower case, runs of other characters -> '_'."""
    return re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_") or "unlabelled"


def track_metric_columns(m: TrackMetrics, prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {f"{prefix}coverage": m.coverage}
    for short, attr in COMPONENTS:
        stats = getattr(m, attr)
        for stat in STATS:
            out[f"{prefix}{short}_{stat}"] = getattr(stats, stat)
    out[f"{prefix}within_1sigma"] = m.within_1sigma
    out[f"{prefix}within_3sigma"] = m.within_3sigma
    out[f"{prefix}max_step_m"] = m.max_step_m
    out[f"{prefix}max_step_excess_m"] = m.max_step_excess_m
    for label, seg in sorted(m.segments.items()):
        s = f"{prefix}seg_{slug(label)}_"
        out[s + "coverage"] = seg.coverage
        for stat in STATS:
            out[f"{s}lat_{stat}"] = getattr(seg.lateral, stat)
            out[f"{s}hz_{stat}"] = getattr(seg.horizontal, stat)
    worst: dict[str, tuple[float, float]] = {}
    for d in m.drift:
        # several tunnels in one drive: keep the worst (nan-safe: a finite value beats nan)
        prev = worst.get(d.label, (math.nan, math.nan))
        worst[d.label] = (_nanmax(prev[0], d.max_error_m), _nanmax(prev[1], d.drift_pct))
    for label, (err, pct) in sorted(worst.items()):
        out[f"{prefix}drift_{slug(label)}_max_error_m"] = err
        out[f"{prefix}drift_{slug(label)}_pct"] = pct
    return {k: float(v) for k, v in out.items()}


def _nanmax(a: float, b: float) -> float:
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return max(a, b)


def evaluation_columns(ev: Evaluation) -> dict[str, float]:
    """Fused metrics, then the RTK-only ones prefixed ``rtk_``."""
    return {**track_metric_columns(ev.fused), **track_metric_columns(ev.rtk_only, RTK_PREFIX)}


def calibration_columns(cal) -> dict[str, float]:
    return {
        "cal_yaw_offset_dps": cal.yaw_offset_rps * RAD2DEG,
        "cal_mount_pitch_deg": cal.mount_pitch_rad * RAD2DEG,
        "cal_wheel_scale": float(cal.wheel_scale),
    }


SEGMENT_SUFFIXES: tuple[str, ...] = ("coverage",) + tuple(f"lat_{s}" for s in STATS) + tuple(f"hz_{s}" for s in STATS)
DRIFT_SUFFIXES: tuple[str, ...] = ("max_error_m", "pct")


def metric_order_key(name: str) -> tuple[int, str, int]:
    """Table order: fused metrics, fused per-segment, calibrations, then the same for rtk_.

    Per-segment columns are grouped by segment (labels sorted), each in the
    fixed order of its suffixes, so the columns read the same for every drive.
    """
    rtk = name.startswith(RTK_PREFIX)
    base = name[len(RTK_PREFIX):] if rtk else name
    if base in TRACK_METRICS:
        return (3 if rtk else 0, "", TRACK_METRICS.index(base))
    if name in CALIBRATION_METRICS:
        return (2, "", CALIBRATION_METRICS.index(name))
    kind, _, rest = base.partition("_")
    suffixes = SEGMENT_SUFFIXES if kind == "seg" else DRIFT_SUFFIXES
    for i, suffix in enumerate(suffixes):
        if rest.endswith("_" + suffix):
            return (4 if rtk else 1, f"{kind}:{rest[: -len(suffix) - 1]}", i)
    return (4 if rtk else 1, f"{kind}:{rest}", len(suffixes))


def is_metric_name(name: str) -> bool:
    """Could ``name`` be a metric column (static, or a per-segment pattern)?"""
    return name in STATIC_METRICS or bool(DYNAMIC_PATTERN.match(name))

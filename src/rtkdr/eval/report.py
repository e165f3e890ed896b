"""Evaluation outputs: terminal table rows, JSON, and the lateral-error plot (PNG)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from rtkdr.eval.metrics import Evaluation, TrackMetrics, error_series
from rtkdr.io.drive import Drive
from rtkdr.io.track import Track

METRIC_ROWS: tuple[tuple[str, str, float, str], ...] = (
    # (label, attribute path, factor, format)
    ("coverage [%]", "coverage", 100.0, "{:.1f}"),
    ("lateral mean [m]", "lateral.mean_m", 1.0, "{:.3f}"),
    ("lateral RMS [m]", "lateral.rms_m", 1.0, "{:.3f}"),
    ("lateral p68 [m]", "lateral.p68_m", 1.0, "{:.3f}"),
    ("lateral p95 [m]", "lateral.p95_m", 1.0, "{:.3f}"),
    ("lateral max [m]", "lateral.max_m", 1.0, "{:.3f}"),
    ("longitudinal RMS [m]", "longitudinal.rms_m", 1.0, "{:.3f}"),
    ("horizontal mean [m]", "horizontal.mean_m", 1.0, "{:.3f}"),
    ("horizontal RMS [m]", "horizontal.rms_m", 1.0, "{:.3f}"),
    ("horizontal p95 [m]", "horizontal.p95_m", 1.0, "{:.3f}"),
    ("horizontal max [m]", "horizontal.max_m", 1.0, "{:.3f}"),
    ("within 1x h_std [%]", "within_1sigma", 100.0, "{:.1f}"),
    ("within 3x h_std [%]", "within_3sigma", 100.0, "{:.1f}"),
    ("largest step [m]", "max_step_m", 1.0, "{:.3f}"),
    ("largest step - driven [m]", "max_step_excess_m", 1.0, "{:.3f}"),
)


def metric_value(m: TrackMetrics, path: str) -> float:
    obj = m
    for part in path.split("."):
        obj = getattr(obj, part)
    return float(obj)


def fmt(value: float, pattern: str) -> str:
    return "-" if value is None or not math.isfinite(value) else pattern.format(value)


def metric_rows(ev: Evaluation) -> list[tuple[str, str, str]]:
    """(metric, RTK only, RTK+DR) rows, the paper's side-by-side table."""
    rows = [(label, fmt(metric_value(ev.rtk_only, p) * f, pat), fmt(metric_value(ev.fused, p) * f, pat)) for label, p, f, pat in METRIC_ROWS]
    for label in ev.fused.segments:
        a, b = ev.rtk_only.segments.get(label), ev.fused.segments[label]
        rows.append((f"[{label}] lateral mean / max [m]",
                     f"{fmt(a.lateral.mean_m, '{:.3f}')} / {fmt(a.lateral.max_m, '{:.3f}')}" if a else "-",
                     f"{fmt(b.lateral.mean_m, '{:.3f}')} / {fmt(b.lateral.max_m, '{:.3f}')}"))
    for d in ev.fused.drift:
        rows.append((f"[{d.label} {d.length_m:.0f} m] max error [m] / drift [%]", "no position",
                     f"{fmt(d.max_error_m, '{:.2f}')} / {fmt(d.drift_pct, '{:.2f}')}"))
    return rows


def evaluation_json(ev: Evaluation) -> dict:
    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x

    return clean(dataclasses.asdict(ev))


def write_json(ev: Evaluation, path: str | Path) -> None:
    Path(path).write_text(json.dumps(evaluation_json(ev), indent=2) + "\n")


def plot_lateral(track: Track, drive: Drive, baseline: Track, path: str | Path, title: str | None = None) -> None:
    """PNG: lateral error against cumulative distance, RTK only and RTK+DR, segments shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rtkdr.eval.drive_eval import evaluation_plane

    plane = evaluation_plane(drive)
    ref = drive.reference
    fused = error_series(track, ref, plane)
    base = error_series(baseline, ref, plane)
    fig, ax = plt.subplots(figsize=(10, 4), dpi=110)
    for seg in drive.segments:
        if seg.label in ("tunnel", "outage", "multipath"):
            m = (fused.t_s >= seg.t_start_s) & (fused.t_s <= seg.t_end_s)
            if m.any():
                ax.axvspan(fused.distance_m[m].min(), fused.distance_m[m].max(), color={"tunnel": "0.85", "outage": "0.9"}.get(seg.label, "#fde2c8"), zorder=0)
    ax.plot(base.distance_m, base.lateral_m, ".", ms=2.5, color="tab:red", label="RTK only")
    ax.plot(fused.distance_m, fused.lateral_m, "-", lw=1.2, color="tab:blue", label="RTK+DR")
    ax.set_xlabel("cumulative distance [m]")
    ax.set_ylabel("lateral error [m] (+ left)")
    ax.set_title(title or f"{drive.name}: lateral error")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)

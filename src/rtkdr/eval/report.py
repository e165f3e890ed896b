"""Evaluation outputs: terminal table rows, JSON, and the lateral-error plot (PNG)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np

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


def _no_position(share_covered: float) -> str:
    return fmt(100.0 * (1.0 - share_covered), "{:.1f}")


def _mean_max(stats) -> str:
    return f"{fmt(stats.mean_m, '{:.3f}')} / {fmt(stats.max_m, '{:.3f}')}"


def _gaps(m: TrackMetrics) -> str:
    g = m.gaps
    if g is None or g.n_gaps == 0:
        return "none"
    return f"{g.n_gaps} / {g.max_gap_s:.1f} s / {fmt(g.max_gap_driven_m, '{:.0f}')} m"


def header(ev: Evaluation) -> tuple[str, str, str]:
    """The table's column names: both named after the drive's fixes (``rtkdr.eval.labels``)."""
    base = ev.baseline_name + (" (same faults)" if ev.baseline_faults else "")
    return ("metric", base, ev.fused_name)


def metric_rows(ev: Evaluation) -> list[tuple[str, str, str]]:
    """(metric, baseline, fused) rows, the paper's side-by-side table, scored fairly.

    Error statistics are on the same epochs for both columns (where both have a
    position); the share of reference epochs without a position is in its own
    row and beside every per-segment figure; steps are only between positions
    no further apart than each stream's gap limit, gaps are listed apart.
    """
    base_c = ev.baseline_common or ev.rtk_only
    fused_c = ev.fused_common or ev.fused
    rows = [
        ("no position [% of epochs]", _no_position(ev.rtk_only.coverage), _no_position(ev.fused.coverage)),
        ("epochs scored (same for both)", str(ev.n_common), str(ev.n_common)),
    ]
    for label, p, f, pat in METRIC_ROWS:
        if p in ("coverage", "max_step_m", "max_step_excess_m"):
            continue
        rows.append((label, fmt(metric_value(base_c, p) * f, pat), fmt(metric_value(fused_c, p) * f, pat)))
    rows.append(("largest step [m]", fmt(ev.rtk_only.max_step_m, "{:.3f}"), fmt(ev.fused.max_step_m, "{:.3f}")))
    rows.append(("largest step - driven [m]", fmt(ev.rtk_only.max_step_excess_m, "{:.3f}"), fmt(ev.fused.max_step_excess_m, "{:.3f}")))
    rows.append(("gaps: n / longest / driven", _gaps(ev.rtk_only), _gaps(ev.fused)))
    for label in ev.fused.segments:
        own_b, own_f = ev.rtk_only.segments.get(label), ev.fused.segments[label]
        com_b, com_f = base_c.segments.get(label), fused_c.segments.get(label)
        name = f"[{label}] lateral mean / max [m]"
        if own_b is None or own_b.coverage == 0:
            # nothing to compare on the same epochs: say what the baseline does, show the fused track's own figures
            rows.append((name, f"no position for {own_f.length_m:.0f} m", _mean_max(own_f.lateral)))
            continue
        b = _mean_max(com_b.lateral)
        if own_b.coverage < 1.0:
            b += f" ({_no_position(own_b.coverage)} % no position)"
        f_cell = _mean_max(com_f.lateral) if com_f else "-"
        if own_f.coverage < 1.0:
            f_cell += f" ({_no_position(own_f.coverage)} % no position)"
        rows.append((name, b, f_cell))
    n_of = Counter(d.label for d in ev.fused.drift)
    k_of: Counter[str] = Counter()
    for d in ev.fused.drift:
        k_of[d.label] += 1
        # two tunnels (or an outage inside a tunnel and another) would give two rows of the same name
        which = f" {k_of[d.label]} of {n_of[d.label]}," if n_of[d.label] > 1 else ""
        bd = next((x for x in ev.rtk_only.drift if x.label == d.label and x.t_start_s == d.t_start_s), None)
        if bd is None or bd.coverage == 0:
            b = f"no position for {d.length_m:.0f} m"
        else:
            b = f"{fmt(bd.max_error_m, '{:.2f}')} / {fmt(bd.drift_pct, '{:.2f}')} ({_no_position(bd.coverage)} % no position)"
        rows.append((f"[{d.label}{which} {d.length_m:.0f} m] max error [m] / drift [%]", b, f"{fmt(d.max_error_m, '{:.2f}')} / {fmt(d.drift_pct, '{:.2f}')}"))
    return rows


def table_caption(ev: Evaluation) -> str:
    """One line under the table: on which epochs it is scored, what the baseline is."""
    share = 100.0 * ev.n_common / ev.fused.n_reference if ev.fused.n_reference else math.nan
    text = (f"{ev.fused.n_reference} reference epochs; errors on the {ev.n_common} ({fmt(share, '{:.0f}')} %) where both have a position. "
            f"{ev.baseline_name} = the drive's own fixes; {ev.fused_name} = the fused track.")
    gaps = [m.gaps.gap_limit_s for m in (ev.rtk_only, ev.fused) if m.gaps is not None]
    if len(gaps) == 2:
        text += (f" Steps are between positions at most {gaps[0]:g} s ({ev.baseline_name}) / {gaps[1]:g} s ({ev.fused_name}) apart;"
                 " longer breaks are gaps.")
    if ev.baseline_faults:
        text += f" The baseline has the track's faults: {', '.join(ev.baseline_faults)}."
    return text


def evaluation_json(ev: Evaluation) -> dict:
    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x

    out = clean(dataclasses.asdict(ev))
    out["baseline_name"] = ev.baseline_name
    out["fused_name"] = ev.fused_name
    return out


def write_json(ev: Evaluation, path: str | Path) -> None:
    from rtkdr.io.outputs import output_file

    output_file(path, "metrics JSON").write_text(json.dumps(evaluation_json(ev), indent=2) + "\n")


def plot_lateral(track: Track, drive: Drive, baseline: Track, path: str | Path, title: str | None = None,
                 baseline_label: str | None = None, fused_label: str | None = None) -> None:
    """PNG: lateral error against cumulative distance, the GNSS-only baseline and the fused track, segments shaded.

    Both are named after the drive's fixes unless ``baseline_label`` / ``fused_label`` say otherwise.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rtkdr.eval.drive_eval import baseline_name, evaluation_plane, fused_name
    from rtkdr.io.outputs import output_file

    output_file(path, "plot PNG")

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
    ax.plot(base.distance_m, base.lateral_m, ".", ms=2.5, color="tab:red", label=baseline_label or baseline_name(drive))
    ax.plot(fused.distance_m, fused.lateral_m, "-", lw=1.2, color="tab:blue", label=fused_label or fused_name(drive))
    ax.set_xlabel("cumulative distance [m]")
    ax.set_ylabel("lateral error [m] (+ left)")
    ax.set_title(title or f"{drive.name}: lateral error")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_outage_drift(runs: list[tuple[str, Track]], drive: Drive, path: str | Path, title: str | None = None) -> None:
    """PNG: horizontal error against distance of every run and of the GNSS-only baseline, outages shaded.

    ``runs``: (label, track) pairs scored against ``drive`` (the drive with the
    outage, whose fixes are the baseline). The dead-reckoning drift through the
    outage shows as the fused track's error growing where the baseline has no points;
    the first run's largest error inside each outage is annotated.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rtkdr.eval.drive_eval import baseline_name, evaluation_plane, rtk_only_track
    from rtkdr.eval.metrics import DRIFT_LABELS
    from rtkdr.io.outputs import output_file

    output_file(path, "plot PNG")
    plane = evaluation_plane(drive)
    ref = drive.reference
    base = error_series(rtk_only_track(drive), ref, plane)
    fig, ax = plt.subplots(figsize=(10, 4.2), dpi=110)
    spans = []
    for seg in drive.segments:
        m = (base.t_s >= seg.t_start_s) & (base.t_s <= seg.t_end_s)
        if seg.label in DRIFT_LABELS and m.any():
            spans.append((base.distance_m[m].min(), base.distance_m[m].max(), m))
            ax.axvspan(spans[-1][0], spans[-1][1], color="0.9", zorder=0)
    ax.plot(base.distance_m, base.horizontal_m, ".", ms=2.5, color="tab:red", label=f"{baseline_name(drive)} (no position in the outage)")
    colours = ("tab:blue", "tab:green", "tab:purple", "tab:orange")
    for k, ((label, track), colour) in enumerate(zip(runs, colours)):
        s = error_series(track, ref, plane)
        ax.plot(s.distance_m, s.horizontal_m, "-", lw=1.3, color=colour, label=label)
        for lo, hi, m in spans if k == 0 else ():  # the first run is the one with the outage
            err = np.where(m, s.horizontal_m, np.nan)
            if np.isfinite(err).any():
                k = int(np.nanargmax(err))
                ax.annotate(f"{err[k]:.1f} m after {s.distance_m[k] - lo:.0f} m of DR", (s.distance_m[k], err[k]),
                            textcoords="offset points", xytext=(8, 6), fontsize=8, color=colour)
    for lo, hi, _ in spans:
        ax.text(0.5 * (lo + hi), ax.get_ylim()[1] * 0.95, f"GNSS outage {hi - lo:.0f} m", ha="center", va="top", fontsize=8, color="0.35")
    ax.set_xlabel("cumulative distance [m]")
    ax.set_ylabel("horizontal error [m]")
    ax.set_title(title or f"{drive.name}: dead-reckoning drift through the outage")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)

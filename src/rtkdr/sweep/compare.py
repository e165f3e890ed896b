"""Two parameter sets on one drive: which parameters differ, and the metrics side by side."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rtkdr.core.config import Params
from rtkdr.eval.metrics import Evaluation
from rtkdr.eval.report import METRIC_ROWS, fmt, metric_value
from rtkdr.io.drive import Drive
from rtkdr.sweep.metrics import calibration_columns, track_metric_columns


@dataclass(frozen=True)
class Comparison:
    drive: str
    params_a: Params
    params_b: Params
    evaluation_a: Evaluation
    evaluation_b: Evaluation
    calibration_a: dict[str, float]
    calibration_b: dict[str, float]
    differences: tuple[tuple[str, Any, Any], ...]  # (key, value in A, value in B), in Params order


def param_differences(a: Params, b: Params) -> tuple[tuple[str, Any, Any], ...]:
    rows_b = {k: v for k, v, _, _ in b.rows()}
    return tuple((k, v, rows_b[k]) for k, v, _, _ in a.rows() if rows_b[k] != v)


def compare_on_drive(drive: Drive, params_a: Params, params_b: Params) -> Comparison:
    """Run both parameter sets over the drive and evaluate each against its reference."""
    from rtkdr.eval import evaluate_drive
    from rtkdr.replay import run_drive

    ra = run_drive(drive, params_a)
    rb = run_drive(drive, params_b)
    return Comparison(
        drive=drive.name,
        params_a=params_a,
        params_b=params_b,
        evaluation_a=evaluate_drive(ra.track, drive),
        evaluation_b=evaluate_drive(rb.track, drive),
        calibration_a=calibration_columns(ra.calibration_end),
        calibration_b=calibration_columns(rb.calibration_end),
        differences=param_differences(params_a, params_b),
    )


def _delta(a: float, b: float, pattern: str) -> str:
    if not (math.isfinite(a) and math.isfinite(b)):
        return "-"
    d = b - a
    return ("+" if d > 0 else "") + pattern.format(d) if d != 0 else "0"


def comparison_rows(c: Comparison) -> list[tuple[str, str, str, str, str]]:
    """(metric, RTK only, A, B, B - A) rows in the units of ``rtkdr eval``'s table."""
    a, b = c.evaluation_a, c.evaluation_b
    rows = []
    for label, path, factor, pattern in METRIC_ROWS:
        va, vb = metric_value(a.fused, path) * factor, metric_value(b.fused, path) * factor
        rows.append((label, fmt(metric_value(a.rtk_only, path) * factor, pattern), fmt(va, pattern), fmt(vb, pattern), _delta(va, vb, pattern)))
    for seg_label in sorted(set(a.fused.segments) | set(b.fused.segments)):
        sa, sb, sr = a.fused.segments.get(seg_label), b.fused.segments.get(seg_label), a.rtk_only.segments.get(seg_label)
        for what in ("mean_m", "max_m"):
            va = getattr(sa.lateral, what) if sa else math.nan
            vb = getattr(sb.lateral, what) if sb else math.nan
            vr = getattr(sr.lateral, what) if sr else math.nan
            rows.append((f"[{seg_label}] lateral {what[:-2]} [m]", fmt(vr, "{:.3f}"), fmt(va, "{:.3f}"), fmt(vb, "{:.3f}"), _delta(va, vb, "{:.3f}")))
    for name, unit_fmt in (("cal_yaw_offset_dps", "{:+.3f}"), ("cal_mount_pitch_deg", "{:+.2f}"), ("cal_wheel_scale", "{:.4f}")):
        va, vb = c.calibration_a[name], c.calibration_b[name]
        rows.append((f"learned {name[4:]}", "", fmt(va, unit_fmt), fmt(vb, unit_fmt), _delta(va, vb, unit_fmt.replace("+", ""))))
    return rows


def comparison_json(c: Comparison) -> dict[str, Any]:
    """Flat metric dicts (the sweep table's names) for RTK only, A and B, plus the differing parameters."""

    def clean(d: dict[str, float]) -> dict[str, float | None]:
        return {k: (v if math.isfinite(v) else None) for k, v in d.items()}

    def value(v: Any) -> Any:
        return list(v) if isinstance(v, tuple) else v

    return {
        "drive": c.drive,
        "differences": [{"key": k, "a": value(va), "b": value(vb)} for k, va, vb in c.differences],
        "rtk_only": clean(track_metric_columns(c.evaluation_a.rtk_only)),
        "a": clean({**track_metric_columns(c.evaluation_a.fused), **c.calibration_a}),
        "b": clean({**track_metric_columns(c.evaluation_b.fused), **c.calibration_b}),
        "params_a": c.params_a.to_dict(),
        "params_b": c.params_b.to_dict(),
    }

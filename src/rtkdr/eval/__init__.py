"""Evaluation as a library (the CLI is a thin layer on top): errors against a reference."""

from rtkdr.eval.metrics import (
    DriftStats,
    ErrorSeries,
    ErrorStats,
    Evaluation,
    GapStats,
    SegmentMetrics,
    TrackMetrics,
    error_series,
    evaluate_track,
)
from rtkdr.eval.drive_eval import EvalError, baseline_name, evaluate_drive, evaluation_plane, fused_name, rtk_only_track, time_overlap_note
from rtkdr.eval.labels import baseline_label, fused_label

__all__ = [
    "DriftStats",
    "ErrorSeries",
    "ErrorStats",
    "EvalError",
    "Evaluation",
    "SegmentMetrics",
    "TrackMetrics",
    "error_series",
    "evaluate_drive",
    "evaluate_track",
    "evaluation_plane",
    "rtk_only_track",
    "baseline_name",
    "fused_name",
    "baseline_label",
    "fused_label",
    "time_overlap_note",
    "GapStats",
]

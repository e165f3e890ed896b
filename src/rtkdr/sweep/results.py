"""The sweep results table, the objective and the best parameter set.

One row per (combination, drive), sorted by job id, so the same sweep gives
the same table whichever engine ran it and in whatever order jobs finished::

    job_id, combo_id, <every swept key, e.g. validation.max_error_m>, drive, drive_path,
    status (ok | failed), error, wall_s, <every metric: see rtkdr.sweep.metrics>

The objective is one metric column, averaged over the drives of a combination
(lower is better unless ``maximize``); a combination with a failed job or a
nan objective on any drive is not ranked, since a mean over fewer drives would
not be comparable.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rtkdr.core.config import ConfigError, Params
from rtkdr.sweep.grid import Combination
from rtkdr.sweep.jobs import JobResult
from rtkdr.sweep.metrics import is_metric_name, metric_order_key, STATIC_METRICS

RESULTS_PARQUET = "results.parquet"
RESULTS_CSV = "results.csv"
BEST_TOML = "best.toml"
LEADING_COLUMNS = ("job_id", "combo_id")
TRAILING_COLUMNS = ("drive", "drive_path", "status", "error", "wall_s")


class ObjectiveError(ConfigError):
    """An objective that is not a metric column (with the closest names)."""


def check_objective(objective: str, available: list[str] | tuple[str, ...] | None = None) -> None:
    """Friendly error unless ``objective`` names a metric column.

    Before the sweep (``available`` None) the static names and the per-segment
    patterns are accepted; afterwards ``available`` are the table's columns.
    """
    names = list(available) if available is not None else list(STATIC_METRICS)
    ok = objective in names if available is not None else is_metric_name(objective)
    if ok:
        return
    close = difflib.get_close_matches(objective, names, n=3, cutoff=0.5)
    hint = f" did you mean {', '.join(close)}?" if close else ""
    listing = ", ".join(names)
    if available is None:
        listing += "; per segment label: seg_<label>_coverage, seg_<label>_lat_mean_m, ..., drift_<label>_max_error_m, drift_<label>_pct"
    raise ObjectiveError(f"--objective '{objective}' is not a metric column.{hint} (metrics: {listing})")


def cell(value: Any) -> Any:
    """A swept value as a table cell: list-valued parameters as their TOML text."""
    if isinstance(value, tuple):
        return "[" + ", ".join(str(v) for v in value) + "]"
    return value


def metric_columns(results: list[JobResult] | tuple[JobResult, ...]) -> list[str]:
    names: set[str] = set()
    for r in results:
        names.update(r.metrics)
    return sorted(names, key=metric_order_key)


def results_rows(results: list[JobResult] | tuple[JobResult, ...], swept_keys: list[str]) -> tuple[list[str], list[dict[str, Any]]]:
    """(column names, rows as dicts) sorted by job id; missing metrics are nan."""
    metrics = metric_columns(results)
    columns = [*LEADING_COLUMNS, *swept_keys, *TRAILING_COLUMNS, *metrics]
    rows = []
    for r in sorted(results, key=lambda r: r.job_id):
        combo = dict(r.combination)
        row: dict[str, Any] = {"job_id": r.job_id, "combo_id": r.combo_id}
        row.update({k: cell(combo.get(k)) for k in swept_keys})
        row.update({"drive": r.drive, "drive_path": r.drive_path, "status": r.status, "error": r.error, "wall_s": r.wall_s})
        row.update({m: r.metrics.get(m, math.nan) for m in metrics})
        rows.append(row)
    return columns, rows


def results_table(results, swept_keys: list[str]):
    """The results as a ``pyarrow.Table`` (metrics float64, nan where missing)."""
    import pyarrow as pa

    columns, rows = results_rows(results, swept_keys)
    metric_set = set(metric_columns(results))
    arrays = []
    for name in columns:
        values = [row[name] for row in rows]
        if name in metric_set or name == "wall_s":
            arrays.append(pa.array(values, type=pa.float64()))
        else:
            arrays.append(pa.array(values))
    return pa.Table.from_arrays(arrays, names=columns)


def write_results(table, out_dir: str | Path) -> tuple[Path, Path]:
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, out / RESULTS_PARQUET)
    pcsv.write_csv(table, out / RESULTS_CSV)
    return out / RESULTS_PARQUET, out / RESULTS_CSV


@dataclass(frozen=True)
class ComboScore:
    """One combination's objective over the drives (``score`` nan when not ranked, ``reason`` says why)."""

    combo_id: str
    combination: Combination
    score: float
    n_drives: int
    reason: str = ""

    @property
    def ranked(self) -> bool:
        return not self.reason


def rank_combinations(
    results: list[JobResult] | tuple[JobResult, ...],
    combinations: list[Combination],
    combo_ids: list[str],
    objective: str,
    maximize: bool = False,
) -> list[ComboScore]:
    """Ranked combinations first (best first; ties keep grid order), then the unranked ones."""
    by_combo: dict[str, list[JobResult]] = {cid: [] for cid in combo_ids}
    for r in results:
        by_combo.setdefault(r.combo_id, []).append(r)
    scores = []
    for position, (combo, cid) in enumerate(zip(combinations, combo_ids)):
        rows = by_combo.get(cid, [])
        failed = [r for r in rows if not r.ok]
        values = [r.metrics.get(objective, math.nan) for r in rows if r.ok]
        if not rows:
            score = ComboScore(cid, combo, math.nan, 0, "no results")
        elif failed:
            score = ComboScore(cid, combo, math.nan, len(rows), f"{len(failed)} of {len(rows)} jobs failed")
        elif not all(math.isfinite(v) for v in values):
            score = ComboScore(cid, combo, math.nan, len(rows), f"{objective} is nan on some drive")
        else:
            score = ComboScore(cid, combo, sum(values) / len(values), len(rows))
        scores.append((position, score))
    ranked = [(p, s) for p, s in scores if s.ranked]
    ranked.sort(key=lambda ps: (-ps[1].score if maximize else ps[1].score, ps[0]))
    return [s for _, s in ranked] + [s for _, s in scores if not s.ranked]


def best_params(base: Params, combination: Combination) -> Params:
    return base.with_overrides(dict(combination), source="sweep")


def best_toml_text(params: Params, best: ComboScore, objective: str, maximize: bool, drives: list[str]) -> str:
    """The full parameters of the best combination, with a comment header saying how it was chosen."""
    from rtkdr.replay.trace import params_toml_text

    sense = "higher" if maximize else "lower"
    header = [
        f"# rtkdr sweep: best of the swept combinations by {objective} = {best.score:.6g}",
        f"# (mean over {best.n_drives} drive(s), {sense} is better): {', '.join(drives)}",
        "# swept values: " + ", ".join(f"{k} = {cell(v)}" for k, v in best.combination),
        "# drive-specific settings from drive.toml still apply when this file is used with --params",
        "",
    ]
    return "\n".join(header) + params_toml_text(params)

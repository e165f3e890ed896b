"""A parameter sweep from start to finish, as a library (``rtkdr sweep`` is a thin layer on top).

    plan = plan_sweep(["drives/a", "drives/b"], ["validation.max_error_m=[0.3,0.5]"], objective="lat_rms_m")
    report = execute_sweep(plan, EngineSpec("dask-local", workers=4), "sweep-out")
    report.best.combination, report.paths
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from rtkdr.core.config import ConfigError, Params
from rtkdr.sweep.executors import EngineSpec, open_executor
from rtkdr.sweep.grid import Combination, GridAxis, cartesian, check_axes, n_combinations, parse_grid, random_combinations
from rtkdr.sweep.jobs import JobResult, JobSpec, combo_id_for, make_jobs, run_job
from rtkdr.sweep.results import (
    BEST_TOML,
    ComboScore,
    best_params,
    best_toml_text,
    check_objective,
    metric_columns,
    rank_combinations,
    results_table,
    write_results,
)
from rtkdr.sweep.runner import SweepOutcome, run_sweep


@dataclass(frozen=True)
class SweepPlan:
    """Everything a sweep will run, decided before any job starts."""

    drives: tuple[str, ...]
    axes: tuple[GridAxis, ...]
    combinations: tuple[Combination, ...]
    combo_ids: tuple[str, ...]
    base: Params  # defaults + --params file + --set: what every combination starts from
    fixed: Combination  # base as overrides (only the keys that differ from the defaults)
    objective: str
    maximize: bool
    jobs: tuple[JobSpec, ...]
    n_grid: int  # size of the full cartesian product (more than len(combinations) with --random)

    @property
    def swept_keys(self) -> list[str]:
        return [a.key for a in self.axes]


def fixed_overrides(base: Params) -> Combination:
    """The keys where ``base`` differs from the defaults, as overrides (sorted by key)."""
    defaults = {k: v for k, v, _, _ in Params().rows()}
    return tuple(sorted((k, v) for k, v, _, _ in base.rows() if defaults[k] != v))


def plan_sweep(
    drives: list[str | Path],
    grids: list[str],
    *,
    objective: str = "lat_rms_m",
    maximize: bool = False,
    random_n: int | None = None,
    seed: int = 0,
    base: Params | None = None,
    overrides: dict[str, Any] | None = None,
) -> SweepPlan:
    """Parse and check the grids and the objective; build the job list (nothing runs yet)."""
    if not drives:
        raise ConfigError("no drives given")
    if not grids:
        raise ConfigError("no --grid given: e.g. --grid 'validation.max_error_m=[0.3,0.5,0.8]'")
    check_objective(objective)
    axes = [parse_grid(g) for g in grids]
    check_axes(axes)
    base = (base or Params()).with_overrides(overrides or {})
    swept = {a.key for a in axes}
    fixed = tuple((k, v) for k, v in fixed_overrides(base) if k not in swept)
    combos = random_combinations(axes, random_n, seed) if random_n is not None else cartesian(axes)
    jobs = make_jobs(list(drives), combos, fixed)
    if len({j.job_id for j in jobs}) != len(jobs):
        raise ConfigError("a drive is listed twice")
    return SweepPlan(
        drives=tuple(str(d) for d in drives),
        axes=tuple(axes),
        combinations=tuple(combos),
        combo_ids=tuple(combo_id_for(c, fixed) for c in combos),
        base=base,
        fixed=fixed,
        objective=objective,
        maximize=maximize,
        jobs=tuple(jobs),
        n_grid=n_combinations(axes),
    )


@dataclass(frozen=True)
class SweepReport:
    outcome: SweepOutcome
    table: Any  # pyarrow.Table, rows sorted by job id
    ranking: tuple[ComboScore, ...]  # best first, unranked combinations last
    best: ComboScore | None  # None when no combination has results on every drive
    paths: tuple[Path, ...]  # files written


def finish_sweep(plan: SweepPlan, outcome: SweepOutcome, out_dir: str | Path) -> SweepReport:
    """Write results.parquet/results.csv, rank the combinations, write best.toml."""
    out = Path(out_dir)
    table = results_table(outcome.results, plan.swept_keys)
    paths = list(write_results(table, out))
    available = metric_columns(outcome.results)
    if available:
        # the table is written first: a wrong per-segment objective should not cost the results
        check_objective(plan.objective, available)
    ranking = rank_combinations(outcome.results, list(plan.combinations), list(plan.combo_ids), plan.objective, plan.maximize)
    best = ranking[0] if ranking and ranking[0].ranked else None
    best_path = out / BEST_TOML
    if best is not None:
        text = best_toml_text(best_params(plan.base, best.combination), best, plan.objective, plan.maximize, [Path(d).name for d in plan.drives])
        best_path.write_text(text)
        paths.append(best_path)
    elif best_path.exists():
        # a best.toml from an earlier sweep in this folder would be mistaken for this one's
        best_path.unlink()
    return SweepReport(outcome, table, tuple(ranking), best, tuple(paths))


def execute_sweep(
    plan: SweepPlan,
    engine: EngineSpec,
    out_dir: str | Path,
    *,
    retry_failed: bool = False,
    on_start: Callable[[int, int], None] | None = None,
    on_result: Callable[[JobResult], None] | None = None,
    job_fn: Callable[[JobSpec], JobResult] = run_job,
) -> SweepReport:
    """Run the plan on the engine (resuming from ``out_dir``'s journal) and write the outputs."""
    with open_executor(engine) as executor:
        outcome = run_sweep(
            list(plan.jobs), executor, out_dir, retry_failed=retry_failed, on_start=on_start, on_result=on_result, job_fn=job_fn
        )
    return finish_sweep(plan, outcome, out_dir)

"""``rtkdr sweep DRIVES... --grid 'key=[v1,v2]' ...``: every parameter combination over every drive."""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.markup import escape

from rtkdr.cli.common import FusionOption, ParamsOption, SetOption, console, err_console, load_params, progress_bar, user_errors, with_fusion

TOP_SHOWN = 5


def engine_from_options(workers: int | None, dask_local: int | None, scheduler: str | None):
    """At most one engine option; default: local processes."""
    from rtkdr.sweep.executors import EngineSpec

    given = [name for name, v in (("--workers", workers), ("--dask-local", dask_local), ("--scheduler", scheduler)) if v is not None]
    if len(given) > 1:
        raise typer.BadParameter(f"choose one engine: {' or '.join(given)}")
    for name, v in (("--workers", workers), ("--dask-local", dask_local)):
        if v is not None and v < 1:
            raise typer.BadParameter(f"{name} must be at least 1, got {v}")
    if dask_local is not None:
        return EngineSpec("dask-local", workers=dask_local)
    if scheduler is not None:
        return EngineSpec("dask", address=scheduler)
    return EngineSpec("processes", workers=workers)


def _cell(v) -> str:
    return str(list(v) if isinstance(v, tuple) else v)


def print_ranking(report, plan) -> None:
    from rich.table import Table as RichTable

    table = RichTable(title=f"best combinations by mean {plan.objective} ({'higher' if plan.maximize else 'lower'} is better)", title_justify="left")
    table.add_column("#", justify="right")
    for key in plan.swept_keys:
        table.add_column(key, justify="right")
    table.add_column(plan.objective, justify="right")
    table.add_column("drives", justify="right")
    for i, s in enumerate(report.ranking[:TOP_SHOWN], start=1):
        combo = dict(s.combination)
        score = f"{s.score:.4f}" if math.isfinite(s.score) else f"[yellow]{escape(s.reason)}[/]"
        table.add_row(str(i) if s.ranked else "-", *(escape(_cell(combo[k])) for k in plan.swept_keys), score, str(s.n_drives))
    console.print(table)
    unranked = [s for s in report.ranking if not s.ranked]
    if unranked:
        console.print(f"[yellow]{len(unranked)} combination(s) not ranked[/] (a failed job or a nan {plan.objective} on some drive)")


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def sweep(
        drives: list[Path] = typer.Argument(..., help="drive folders (each with reference.csv)"),
        grid: list[str] = typer.Option(None, "--grid", "-g", help="one swept parameter: key=[v1,v2,...] (TOML values); repeat for more"),
        random_n: int = typer.Option(None, "--random", help="run N seeded random combinations of the grids instead of all"),
        seed: int = typer.Option(0, "--seed", help="seed of --random"),
        objective: str = typer.Option("lat_rms_m", "--objective", help="metric column to optimise, averaged over the drives"),
        maximize: bool = typer.Option(False, "--maximize", help="higher objective is better (e.g. coverage)"),
        out: Path = typer.Option(Path("sweep-out"), "--out", "-o", help="folder for results.parquet/.csv, best.toml and the resume journal"),
        workers: int = typer.Option(None, "--workers", "-j", help="local worker processes (default: all CPUs)"),
        dask_local: int = typer.Option(None, "--dask-local", help="run on a Dask LocalCluster with N worker processes"),
        scheduler: str = typer.Option(None, "--scheduler", help="run on an existing Dask cluster: tcp://HOST:PORT"),
        retry_failed: bool = typer.Option(False, "--retry-failed", help="run jobs that failed in an earlier run again (default: keep them)"),
        params: Path = ParamsOption,
        set_: list[str] = SetOption,
        fusion: str = FusionOption,
    ) -> None:
        """Sweep parameter combinations over drives; write a results table and the best parameter set.

        Re-running with the same --out resumes: jobs already in its journal are skipped.
        """
        from rtkdr.cli.replay import require_pyarrow
        from rtkdr.sweep import EngineError, SweepInterrupted, execute_sweep, plan_sweep

        require_pyarrow("sweep")
        from rtkdr.io.outputs import output_folder, writing

        output_folder(out, "sweep output folder")  # a file in the way is one clear line, before any job runs
        engine = engine_from_options(workers, dask_local, scheduler)
        missing = [str(d) for d in drives if not d.exists()]
        if missing:
            raise typer.BadParameter(f"no such drive folder: {', '.join(missing)}", param_hint="DRIVES")
        base, overrides = load_params(params, with_fusion(set_, fusion))
        plan = plan_sweep(drives, list(grid or []), objective=objective, maximize=maximize, random_n=random_n, seed=seed, base=base, overrides=overrides)
        picked = f" ({len(plan.combinations)} of {plan.n_grid} drawn with seed {seed})" if random_n is not None else ""
        console.print(
            f"{len(plan.combinations)} combination(s){picked} x {len(plan.drives)} drive(s) = {len(plan.jobs)} jobs "
            f"on {engine.describe()} -> {out}"
        )
        if random_n is not None and random_n > plan.n_grid:
            console.print(f"[yellow]note:[/] --random {random_n} is more than the grid has: running all {plan.n_grid}")

        from rtkdr.sweep.progress import SweepProgress

        progress = SweepProgress()
        with progress_bar() as bar:
            task = bar.add_task("sweep", total=None)

            def on_start(n_pending: int, n_skipped: int) -> None:
                if n_skipped:
                    bar.console.print(f"resuming: skipped {n_skipped} finished job(s) found in {out / 'journal.jsonl'}")
                progress.start(n_pending, n_skipped)
                bar.update(task, total=n_pending, description=escape(progress.line()))

            def on_result(r) -> None:
                if not r.ok:
                    bar.console.print(f"[yellow]failed[/] {r.job_id} {escape(r.drive)} {escape(_cell(dict(r.combination)))}: {escape(r.error)}")
                progress.add(r)
                bar.update(task, advance=1, description=escape(progress.line()))

            try:
                with writing(out, "sweep output folder"):  # the journal and the tables: a disk full meanwhile is one line
                    report = execute_sweep(plan, engine, out, retry_failed=retry_failed, on_start=on_start, on_result=on_result)
            except SweepInterrupted as exc:
                err_console.print(f"[bold yellow]{escape(str(exc))}[/]")
                raise typer.Exit(130) from None
            except EngineError as exc:
                err_console.print(f"[bold red]error:[/] {escape(str(exc))}")
                raise typer.Exit(2) from None

        o = report.outcome
        console.print(
            f"{o.n_jobs} jobs: {o.n_run} run, {o.n_skipped} skipped (already in the journal), "
            f"{o.n_failed} failed" + (f", {o.n_lost} lost by the engine (retried next run)" if o.n_lost else "")
        )
        if o.bad_journal_lines:
            console.print(f"[yellow]note:[/] {len(o.bad_journal_lines)} unreadable journal line(s) ignored (lines {', '.join(map(str, o.bad_journal_lines[:10]))}): their jobs count as not finished")
        print_ranking(report, plan)
        for path in report.paths:
            console.print(f"[green]wrote[/] {path}")
        if report.best is None:
            err_console.print("[bold red]no combination has results on every drive: no best.toml[/]")
            raise typer.Exit(1)

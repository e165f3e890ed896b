"""``rtkdr bench accuracy`` and ``rtkdr bench robustness``: the simulated benchmarks, PASS/FAIL per target.

Both exit 1 when any target fails (2 on a usage error), so scripts and CI can rely on the code.
"""

from __future__ import annotations

import time
from pathlib import Path

import typer

from rtkdr.cli.common import SetOption, err_console, overrides_from, user_errors

FAIL_EXIT = 1
FusionsOption = typer.Option(False, "--fusions", help="instead: the paper blend, the Kalman filter, the filter + RTS smoother and the factor graph "
                             "side by side on the same drives (exit 1 unless the smoother beats the filter wherever there is an outage)")


def _side_by_side(cases, jobs: int, overrides: dict) -> None:
    """``--fusions``: every case with the three fusion variants, one table (exit 1 on its FAIL)."""
    from rtkdr.bench.fusions import all_passed, format_table, run_cases
    from rtkdr.cli.common import progress_bar

    t0 = time.perf_counter()
    with progress_bar() as bar:
        task = bar.add_task("fusions", total=len(cases))
        results = run_cases(cases, jobs, overrides, progress=lambda r: bar.update(task, advance=1, description=f"{r.case.label} seed {r.case.seed}"))
    typer.echo(format_table(results, time.perf_counter() - t0))
    if not all_passed(results):
        raise typer.Exit(FAIL_EXIT)


def register(app: typer.Typer) -> None:
    bench = typer.Typer(help="Benchmarks (the same as benchmarks/*.py); exit 1 on any FAIL.", no_args_is_help=True)

    @bench.command()
    @user_errors
    def accuracy(
        seeds: list[int] = typer.Option([0, 1, 2], "--seed", min=0, help="simulator seeds, 0 or more (repeat the option)"),
        scenario: list[str] = typer.Option(None, "--scenario", help="presets to run (default: the whole suite)"),
        set_: list[str] = SetOption,
        fusions: bool = FusionsOption,
        jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="worker processes for --fusions"),
    ) -> None:
        """Simulate the suite, run RTK-only beside RTK+DR, score every target (exit 1 on a FAIL)."""
        from rtkdr.bench.accuracy import SCENARIOS, all_passed, format_table, run_suite

        chosen = tuple(scenario) if scenario else SCENARIOS
        unknown = [s for s in chosen if s not in SCENARIOS]
        if unknown:
            raise typer.BadParameter(f"unknown scenario {', '.join(unknown)} (choose from {', '.join(SCENARIOS)})")
        if fusions:
            from rtkdr.bench.fusions import accuracy_cases

            _side_by_side(accuracy_cases(chosen, tuple(seeds)), jobs, overrides_from(set_))
            return
        with err_console.status("simulating and running ...") as status:
            summaries = run_suite(list(seeds), chosen, overrides_from(set_), progress=lambda m: status.update(m))
        typer.echo(format_table(summaries))  # plain text: the table is wider than a terminal rich would wrap at
        if not all_passed(summaries):
            raise typer.Exit(FAIL_EXIT)

    @bench.command()
    @user_errors
    def robustness(
        cell: list[str] = typer.Option(None, "--cell", help="cells to run, by name or shell pattern, e.g. 'deep-urban/*' "
                                       "(repeat; default: the whole matrix; --list shows the names)"),
        seeds: list[int] = typer.Option(None, "--seed", min=0, help="simulator seeds, 0 or more (repeat the option; default 0-9)"),
        seed_range: str = typer.Option(None, "--seeds", metavar="A-B", help="a seed range, e.g. 0-9 (or one seed, 3; "
                                       "parts joined by commas), added to any --seed; default 0-9"),
        jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="worker processes (results are the same for any number)"),
        json_file: Path = typer.Option(None, "--json", help="also write every run's scores to this JSON file"),
        list_: bool = typer.Option(False, "--list", help="print the cell names and exit"),
        set_: list[str] = SetOption,
        fusions: bool = FusionsOption,
        smooth: bool = typer.Option(False, "--smooth", help="score the offline track (rtkdr run --smooth: the factor graph) instead of the causal one"),
    ) -> None:
        """The estimator on every receiver and road (issue 11): scenario x GNSS profile x vehicle profile x seeds.

        One row per cell (worst seed per criterion, value and PASS/FAIL; below it the 90th percentile over the seeds);
        criteria and their reasons: docs/benchmarks.md. Exit 1 on any FAIL.
        """
        from rtkdr.bench.robustness import SEEDS, CellSelectionError, SeedRangeError, parse_seeds, run_matrix, select_cells
        from rtkdr.bench.robustness_report import format_table, write_json
        from rtkdr.cli.common import progress_bar

        try:
            cells = select_cells(list(cell) if cell else None)
        except CellSelectionError as exc:
            raise typer.BadParameter(str(exc), param_hint="--cell") from None
        if list_:
            typer.echo("\n".join(c.name for c in cells))
            return
        try:
            ranged = parse_seeds(seed_range) if seed_range is not None else ()
        except SeedRangeError as exc:
            raise typer.BadParameter(str(exc), param_hint="--seeds") from None
        chosen_seeds = tuple(sorted(set(seeds or ()) | set(ranged))) if (seeds or ranged) else SEEDS
        if json_file is not None:
            from rtkdr.io.outputs import output_file

            output_file(json_file, "benchmark JSON")  # writable, before the matrix runs
        if fusions:
            from rtkdr.bench.fusions import robustness_cases

            _side_by_side(robustness_cases(cells, chosen_seeds), jobs, overrides_from(set_))
            return
        t0 = time.perf_counter()
        with progress_bar() as bar:
            task = bar.add_task("robustness", total=len(cells) * len(chosen_seeds))

            def advance(rec) -> None:
                bar.update(task, advance=1, description=f"{rec.cell} seed {rec.seed} {'ok' if rec.passed else 'FAIL'}")

            import functools

            from rtkdr.bench.robustness import run_one

            results = run_matrix(cells, chosen_seeds, jobs, overrides_from(set_), progress=advance,
                                 runner=functools.partial(run_one, smooth=True) if smooth else None)
        wall = time.perf_counter() - t0
        typer.echo(format_table(results, wall))
        if json_file is not None:
            from rtkdr.io.outputs import atomic_output

            with atomic_output(json_file, "benchmark JSON") as partial:
                write_json(results, partial, wall)
            written = json_file
            err_console.print(f"wrote {written}", highlight=False, markup=False)
        if not all(r.passed for r in results):
            raise typer.Exit(FAIL_EXIT)

    app.add_typer(bench, name="bench")

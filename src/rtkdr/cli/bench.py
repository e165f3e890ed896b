"""``rtkdr bench accuracy``: the simulated accuracy benchmark with PASS/FAIL per target."""

from __future__ import annotations

import typer

from rtkdr.cli.common import SetOption, err_console, overrides_from, user_errors


def register(app: typer.Typer) -> None:
    bench = typer.Typer(help="Benchmarks (the same as benchmarks/*.py).", no_args_is_help=True)

    @bench.command()
    @user_errors
    def accuracy(
        seeds: list[int] = typer.Option([0, 1, 2], "--seed", help="simulator seeds (repeat the option)"),
        scenario: list[str] = typer.Option(None, "--scenario", help="presets to run (default: the whole suite)"),
        set_: list[str] = SetOption,
    ) -> None:
        """Simulate the suite, run RTK-only beside RTK+DR, score every target."""
        from rtkdr.bench.accuracy import SCENARIOS, format_table, run_suite

        chosen = tuple(scenario) if scenario else SCENARIOS
        unknown = [s for s in chosen if s not in SCENARIOS]
        if unknown:
            raise typer.BadParameter(f"unknown scenario {', '.join(unknown)} (choose from {', '.join(SCENARIOS)})")
        with err_console.status("simulating and running ...") as status:
            summaries = run_suite(list(seeds), chosen, overrides_from(set_), progress=lambda m: status.update(m))
        typer.echo(format_table(summaries))  # plain text: the table is wider than a terminal rich would wrap at

    app.add_typer(bench, name="bench")

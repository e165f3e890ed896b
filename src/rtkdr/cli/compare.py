"""``rtkdr compare DRIVE --a P1.toml --b P2.toml``: two parameter sets on one drive, side by side."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table as RichTable

from rtkdr.cli.common import console, load_params, user_errors


def _show(value) -> str:
    return str(list(value) if isinstance(value, tuple) else value)


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def compare(
        drive: Path = typer.Argument(..., help="drive folder with reference.csv"),
        a: Path = typer.Option(None, "--a", help="TOML parameter file of set A (default: the defaults, with the drive.toml settings)"),
        b: Path = typer.Option(None, "--b", help="TOML parameter file of set B (default: the defaults, with the drive.toml settings)"),
        set_a: list[str] = typer.Option(None, "--set-a", help="override one parameter of A: key=value"),
        set_b: list[str] = typer.Option(None, "--set-b", help="override one parameter of B: key=value"),
        json_out: str = typer.Option(None, "--json", help="also write the comparison as JSON to this file ('-': print it instead of the tables)"),
    ) -> None:
        """Run two parameter sets on the same drive; print the GNSS-only baseline, A and B side by side."""
        from rtkdr.io.drive import load_drive
        from rtkdr.replay import params_for_drive
        from rtkdr.sweep.compare import compare_on_drive, comparison_json, comparison_rows

        from rtkdr.io.outputs import atomic_output, output_file

        if json_out and json_out != "-":
            output_file(json_out, "comparison JSON")  # writable, before the two runs
        base_a, over_a = load_params(a, set_a)
        base_b, over_b = load_params(b, set_b)
        d = load_drive(drive)
        pa = params_for_drive(d, base_a, over_a)
        pb = params_for_drive(d, base_b, over_b)
        with console.status(f"running A and B on {d.name}"):
            c = compare_on_drive(d, pa, pb)
        if json_out == "-":
            typer.echo(json.dumps(comparison_json(c), indent=2))
            return
        name_a = f"A ({a.name})" if a else "A"
        name_b = f"B ({b.name})" if b else "B"
        if c.differences:
            diff = RichTable(title="parameters that differ", title_justify="left")
            diff.add_column("key")
            diff.add_column(name_a, justify="right")
            diff.add_column(name_b, justify="right")
            for key, va, vb in c.differences:
                diff.add_row(key, escape(_show(va)), escape(_show(vb)))
            console.print(diff)
        else:
            console.print("[yellow]A and B have the same parameters[/]")
        table = RichTable(title=f"{c.drive}: {c.evaluation_a.fused.n_reference} reference epochs", title_justify="left")
        table.add_column("metric")
        for col in (escape(c.evaluation_a.baseline_name), name_a, name_b, "B - A"):
            table.add_column(col, justify="right")
        for row in comparison_rows(c):
            table.add_row(*(escape(x) for x in row))
        console.print(table)
        console.print("each column is scored on every epoch it has a position for (as the sweep ranks runs); "
                      "`rtkdr eval` scores a track and the GNSS baseline on the epochs both have, so its figures can "
                      "differ a little", style="dim", soft_wrap=True)
        if json_out:
            with atomic_output(json_out, "comparison JSON") as partial:
                partial.write_text(json.dumps(comparison_json(c), indent=2) + "\n")
            console.print(f"[green]wrote[/] {json_out}")

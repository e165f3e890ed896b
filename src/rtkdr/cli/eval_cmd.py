"""``rtkdr eval track.csv DRIVE``: errors against the reference, RTK-only beside RTK+DR."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table as RichTable

from rtkdr.cli.common import console, user_errors


def print_evaluation(ev) -> None:
    from rtkdr.eval.report import metric_rows

    table = RichTable(title=f"{ev.drive}: {ev.fused.n_reference} reference epochs", title_justify="left")
    table.add_column("metric")
    table.add_column("RTK only", justify="right")
    table.add_column("RTK+DR", justify="right")
    for row in metric_rows(ev):
        table.add_row(*(escape(c) for c in row))
    console.print(table)


def register(app: typer.Typer) -> None:
    @app.command("eval")
    @user_errors
    def eval_(
        track: Path = typer.Argument(..., help="track CSV (from rtkdr run, or any with t_s, lat_deg, lon_deg)"),
        drive: Path = typer.Argument(..., help="drive folder with reference.csv"),
        json_out: Path = typer.Option(None, "--json", help="write the metrics as JSON"),
        plot: Path = typer.Option(None, "--plot", help="write a PNG of lateral error against distance"),
    ) -> None:
        """Evaluate a track: lateral/longitudinal/horizontal errors, coverage, per segment, drift."""
        from rtkdr.eval import evaluate_drive, rtk_only_track
        from rtkdr.eval.report import plot_lateral, write_json
        from rtkdr.io.drive import load_drive
        from rtkdr.io.track import read_track_csv

        d = load_drive(drive)
        t = read_track_csv(track)
        ev = evaluate_drive(t, d)
        print_evaluation(ev)
        if json_out:
            write_json(ev, json_out)
            console.print(f"[green]wrote[/] {json_out}")
        if plot:
            plot_lateral(t, d, rtk_only_track(d), plot)
            console.print(f"[green]wrote[/] {plot}")

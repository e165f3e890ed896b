"""``rtkdr eval track.csv DRIVE``: errors against the reference, the GNSS-only baseline beside the fused track on the same epochs."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table as RichTable

from rtkdr.cli.common import StrictOption, console, err_console, read_track, settle, user_errors


def is_warning(note: str) -> bool:
    """An evaluation note that is a warning (printed yellow; an error under --strict)."""
    return "do not overlap" in note or "unfaulted" in note or "empty" in note


def print_evaluation(ev) -> None:
    from rtkdr.eval.report import header, metric_rows, table_caption

    for note in ev.notes:
        style = "yellow" if is_warning(note) else "dim"
        (err_console if style == "yellow" else console).print(f"[{style}]{'warning' if style == 'yellow' else 'note'}:[/] {escape(note)}", soft_wrap=True)
    table = RichTable(title=f"{escape(ev.drive)}: {ev.fused.n_reference} reference epochs", title_justify="left",
                      caption=escape(table_caption(ev)), caption_justify="left")
    names = header(ev)
    table.add_column(escape(names[0]))
    table.add_column(escape(names[1]), justify="right")
    table.add_column(escape(names[2]), justify="right")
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
        unfaulted_baseline: bool = typer.Option(
            False, "--unfaulted-baseline",
            help="for a track run with --fault: compare with the drive's GNSS as recorded (default: the baseline gets the same faults)",
        ),
        strict: bool = StrictOption,
    ) -> None:
        """Evaluate a track: lateral/longitudinal/horizontal errors, coverage, per segment, drift, steps and gaps.

        Exit code 3 for a track from another drive (no time in common with the reference, or a median error beyond 1 km) instead of a table of such errors; with --strict also on any warning (README "Exit codes").
        """
        from rtkdr.eval import evaluate_drive, rtk_only_track
        from rtkdr.eval.drive_eval import faulted_baseline_drive
        from rtkdr.eval.report import plot_lateral, write_json
        from rtkdr.io.drive import load_drive
        from rtkdr.io.outputs import atomic_output, output_file

        for path, what in ((json_out, "metrics JSON"), (plot, "plot PNG")):
            if path is not None:
                output_file(path, what)  # before the work: the table is not printed and then lost
        d = load_drive(drive)
        t = read_track(track)
        from rtkdr.eval.sanity import eval_findings

        settle([f.message for f in eval_findings(t, d)], [], strict)  # a track of another drive: exit 3, not a table of 10^6 m
        ev = evaluate_drive(t, d, apply_track_faults=not unfaulted_baseline)
        print_evaluation(ev)
        settle([], [n for n in ev.notes if is_warning(n)], strict)
        if json_out:
            with atomic_output(json_out, "metrics JSON") as partial:
                write_json(ev, partial)
            console.print(f"[green]wrote[/] {json_out}", soft_wrap=True)
        if plot:
            scored = faulted_baseline_drive(d, ev.baseline_faults) if ev.baseline_faults else d
            with atomic_output(plot, "plot PNG") as partial:
                plot_lateral(t, scored, rtk_only_track(scored), partial, baseline_label=ev.baseline_name)
            console.print(f"[green]wrote[/] {plot}", soft_wrap=True)

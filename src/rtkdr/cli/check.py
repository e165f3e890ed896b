"""``rtkdr check DRIVE``: commissioning a new car. Its sensor conventions and clocks, estimated from the data
alone, each finding with its evidence and confidence, and the drive.toml lines to add (docs/check.md).

Exit codes: 0 every convention consistent or decided (a decided fix is printed as drive.toml lines and
applied by ``rtkdr run``); 1 something looks wrong that the data cannot settle (a suspect convention, streams
that never overlap, a clock in ms); 2 the drive cannot be read (one red line).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich import box
from rich.markup import escape
from rich.table import Table

from rtkdr.cli.common import console, err_console, user_errors

STYLE = {"ok": "green", "fixable": "yellow", "suspect": "red", "wrong": "red", "not observable": "dim", "info": "cyan"}


def print_check(report) -> None:
    """The findings as a rich table, then the drive.toml lines."""
    t = Table(title=f"conventions of {escape(report.drive)}", title_justify="left", box=box.SIMPLE_HEAD)
    t.add_column("check", no_wrap=True)
    t.add_column("verdict", no_wrap=True)
    t.add_column("confidence", no_wrap=True)
    t.add_column("finding (signal: evidence)", overflow="fold")
    for f in report.findings:
        style = STYLE.get(str(f.verdict), "")
        t.add_row(str(f.check), f"[{style}]{f.verdict}[/]", str(f.confidence),
                  f"{escape(f.summary)}\n[dim]{escape(f.signal)}: {escape(f.evidence)}[/]")
    console.print(t)
    for f in report.findings:
        if f.alternatives:  # two sensors disagree and the data cannot say which: both named, neither added
            console.print(f"{escape(str(f.check))}: the data cannot say which sensor is wrong; find out (a turn, the sensors' "
                          "data sheets), then put one of these in drive.toml, not both:", soft_wrap=True)
            console.print(escape("\n".join(f"[{t.section}]\n{t.text()}" for t in f.alternatives)), highlight=False)
    text = report.toml_text()
    if text:
        console.print("drive.toml lines to add (docs/check.md):")
        console.print(escape(text), highlight=False)
    else:
        console.print("drive.toml: nothing to add")


def conventions_for_run(drive, accept: bool):
    """`rtkdr run`'s convention step: the drive with the high-confidence fixes applied, each said as a warning;
    a sensor convention that looks wrong but cannot be decided is exit 2 naming the signal and the evidence
    (unless ``accept``: then a warning and the drive as it is)."""
    from rtkdr.check import check_drive

    report = check_drive(drive)
    for f in report.findings:
        if f.applies:
            lines = "; ".join(t.text().replace("  # ", " (") + ")" for t in f.toml)
            console.print(f"[yellow]warning:[/] {escape(f.check)}: {escape(f.summary)}: corrected for this run "
                          f"({escape(f.evidence)}); to keep it, drive.toml: {escape(lines)}", soft_wrap=True)
    blocking = [f for f in report.findings if f.blocks_run]
    for f in blocking:
        where = f"{f.check}: {f.signal} {f.summary} ({f.evidence}; confidence {f.confidence})"
        if f.alternatives:
            where = f"{f.check}: {f.summary} ({f.signal}: {f.evidence}); drive.toml, {f.alternatives_text()}, whichever sensor is wrong"
        if accept:
            console.print(f"[yellow]warning:[/] {escape(where)}: not corrected (--accept-conventions)", soft_wrap=True)
        else:
            err_console.print(f"[bold red]error:[/] {escape(where)}: run `rtkdr check {escape(str(drive.folder))}`, "
                              "fix drive.toml, or --accept-conventions to run as it is", soft_wrap=True)
    if blocking and not accept:
        raise typer.Exit(2)
    return report.correction().apply(drive)


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def check(
        drive: Path = typer.Argument(..., help="drive folder (docs/drive_format.md)"),
        json_out: Path = typer.Option(None, "--json", help="also write the findings as JSON to this file"),
    ) -> None:
        """Estimate a new car's sensor conventions from the data: yaw-rate sign and unit, wheel-speed unit, IMU
        axes, clocks and the GNSS-bus offset; print the drive.toml lines to add. Exit 0: consistent or decided;
        1: something looks wrong that the data cannot settle; 2: the drive cannot be read."""
        from rtkdr.check import check_drive
        from rtkdr.io.drive import load_drive
        from rtkdr.io.outputs import atomic_output, output_file

        if json_out is not None:
            output_file(json_out, "findings JSON")
        report = check_drive(load_drive(drive))
        print_check(report)
        if json_out is not None:
            with atomic_output(json_out, "findings JSON") as partial:
                partial.write_text(json.dumps(report.as_dict(), indent=2, default=float, allow_nan=True) + "\n", encoding="utf-8")
            console.print(f"[green]wrote[/] {escape(str(json_out))}")
        if report.exit_code:
            console.print("[red]something looks wrong that the data cannot settle (exit 1): see the suspect and wrong rows[/]")
        raise typer.Exit(report.exit_code)

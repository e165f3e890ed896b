"""``rtkdr convert DRIVE -o OUT``: any drive (CSV tables or raw logs) as normalised tables."""

from __future__ import annotations

from pathlib import Path

import typer
from rich import box
from rich.markup import escape
from rich.table import Table

from rtkdr.cli.common import console, err_console, user_errors


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def convert(
        drive: Path = typer.Argument(..., help="drive folder (CSV tables and/or raw logs)"),
        output: Path = typer.Option(..., "--output", "-o", help="drive folder to write (new or empty)"),
        fmt: str = typer.Option("csv", "--format", "-f", help="csv (readable by every rtkdr command) or parquet (pyarrow)"),
        force: bool = typer.Option(False, "--force", help="write into a non-empty folder (its old tables are replaced)"),
    ) -> None:
        """Write a drive's streams as DRIVE_FORMAT tables (gnss, wheels, yaw_rate, imu, reference, segments)."""
        from rtkdr.io.convert import ConvertError, convert_drive
        from rtkdr.io.outputs import atomic_folder, output_folder

        output_folder(output, "converted drive folder")  # writable, before the drive is read
        try:
            # a failure leaves no half-written folder: the files it added removed, the folder too if made above
            with atomic_folder(output, "converted drive folder"):
                result = convert_drive(drive, output, fmt.lower(), overwrite=force)
        except BaseException as exc:
            if isinstance(exc, ConvertError):
                err_console.print(f"[bold red]error:[/] {escape(str(exc))}", soft_wrap=True)
                raise typer.Exit(2) from None
            raise
        t = Table(title=f"wrote {escape(str(result.out))} ({result.fmt})", title_justify="left", box=box.SIMPLE_HEAD)
        t.add_column("file")
        t.add_column("rows", justify="right")
        for name, rows in result.files:
            if name.endswith(f".{result.fmt}"):
                what = str(rows)
            elif name == "drive.toml":
                what = "copied + note" if (result.source / "drive.toml").exists() else "written (name + note)"
            else:
                what = "copied"
            t.add_row(escape(name), what)
        console.print(t)
        for d in result.dropped:
            console.print(f"[yellow]not written:[/] {d.table}: {d.count} x {escape(d.reason)}")
        for note in result.notes:
            console.print(f"[dim]note:[/] {escape(note)}")

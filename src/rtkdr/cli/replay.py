"""``rtkdr replay DRIVE --trace trace.parquet``: run a drive and record every internal variable."""

from __future__ import annotations

from pathlib import Path

import typer

from rtkdr.cli.common import FusionOption, ParamsOption, SetOption, console, load_params, print_reports, progress_bar, user_errors, with_fusion


def require_pyarrow(what: str) -> None:
    """A friendly message instead of an ImportError when the optional dependency is missing."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        raise typer.BadParameter(f"{what} needs pyarrow: pip install 'rtkdr[parquet]'") from None


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def replay(
        drive: Path = typer.Argument(..., help="drive folder (docs/drive_format.md)"),
        trace: Path = typer.Option(..., "--trace", "-t", help="trace file to write: .parquet (default) or .csv"),
        output: Path = typer.Option(None, "--output", "-o", help="also write the fused track CSV"),
        params: Path = ParamsOption,
        set_: list[str] = SetOption,
        fusion: str = FusionOption,
    ) -> None:
        """Replay a drive and write a trace: every StepOutput field at every speed-sensor step."""
        from rtkdr.io.drive import load_drive
        from rtkdr.io.track import write_track_csv
        from rtkdr.replay import params_for_drive
        from rtkdr.replay.trace import trace_drive, write_trace

        require_pyarrow("--trace")
        if trace.suffix.lower() not in (".parquet", ".csv"):
            raise typer.BadParameter(f"{trace.name}: a trace is .parquet or .csv (the suffix picks the format)", param_hint="--trace")
        from rtkdr.io.outputs import atomic_output, output_file

        output_file(trace, "trace file")  # checked before the work
        if output is not None:
            output_file(output, "track CSV")
        base, overrides = load_params(params, with_fusion(set_, fusion))
        d = load_drive(drive)
        p = params_for_drive(d, base, overrides)
        with progress_bar() as bar:
            task = bar.add_task(f"replaying {d.name}", total=1.0)
            result, tr = trace_drive(d, p, progress=lambda f: bar.update(task, completed=f))
        with atomic_output(trace, "trace file") as partial:  # no truncated trace on a full disk
            write_trace(tr, partial)
        path = trace
        console.print(f"[green]wrote[/] {path}: {len(tr)} rows x {len(tr.columns)} columns (parameters, drive name and rtkdr {tr.rtkdr_version} in the metadata)")
        if output is not None:
            with atomic_output(output, "track CSV") as partial:
                write_track_csv(result.track, partial)
            console.print(f"[green]wrote[/] {output}")
        for note in result.notes:
            console.print(f"[yellow]note:[/] {note}")
        print_reports(result.read_reports, result.engine_rejections)

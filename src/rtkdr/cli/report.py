"""``rtkdr report DRIVE [TRACK] -o report.html``: metrics, read counts, plots and the viewer in one HTML file."""

from __future__ import annotations

from pathlib import Path

import typer

from rtkdr.cli.common import ParamsOption, SetOption, console, progress_bar, user_errors
from rtkdr.cli.view import LanesOption, OriginOption, resolve_lane_map


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def report(
        drive: Path = typer.Argument(..., help="drive folder with reference.csv"),
        track: Path = typer.Argument(None, help="track CSV; without it the estimator is run on the drive first"),
        out: Path = typer.Option(Path("report.html"), "--out", "-o", help="HTML file to write"),
        lanes: Path = LanesOption,
        origin: str = OriginOption,
        params_file: Path = ParamsOption,
        sets: list[str] = SetOption,
    ) -> None:
        """Write a one-file HTML report: drive, GNSS-only vs fused (GNSS+DR) metrics, skipped records, lateral plot, lane match, viewer."""
        from rtkdr.cli.common import load_params
        from rtkdr.io.drive import load_drive
        from rtkdr.io.errors import ReadReport
        from rtkdr.replay import params_for_drive, run_drive
        from rtkdr.viewer.report import write_report
        from rtkdr.viewer.tracks import track_from_csv

        from rtkdr.io.outputs import atomic_output, output_file

        output_file(out, "report HTML")  # checked before the work
        d = load_drive(drive)
        lane_map = resolve_lane_map(lanes, drive, origin)
        run = None
        view_track = None
        if track is None:
            base, overrides = load_params(params_file, sets)
            with progress_bar() as bar:
                task = bar.add_task("running the estimator", total=1.0)
                run = run_drive(d, params_for_drive(d, base, overrides), progress=lambda f: bar.update(task, completed=f))
            t = run.track
        else:
            if params_file is not None or sets:
                raise typer.BadParameter("--params/--set only apply when the report runs the estimator (no TRACK given)")
            view_track = track_from_csv(track, track.stem, "fused", ReadReport(track.name))
            t = view_track.track
        with atomic_output(out, "report HTML") as partial:
            write_report(d, t, partial, lane_map=lane_map, run=run, track_view=view_track)
        console.print(f"[green]wrote[/] {out} ({out.stat().st_size / 1e6:.1f} MB, works offline)")

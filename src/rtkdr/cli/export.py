"""``rtkdr export TRACK -o FILE``: a track in the format its suffix names (.gpx, .kml, .geojson, .tum, ...)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import typer

from rtkdr.cli.common import console, read_track, user_errors


def register(app: typer.Typer) -> None:
    from rtkdr.export import EXPORTERS

    formats = ", ".join(f"{s} ({e.name})" for s, e in sorted(EXPORTERS.items()))

    @app.command("export")
    @user_errors
    def export(
        track: Path = typer.Argument(..., help="track CSV (from rtkdr run, or any with t_s, lat_deg, lon_deg)"),
        output: Path = typer.Option(..., "--output", "-o", help=f"file to write; its suffix picks the format: {formats}"),
        drive: Path = typer.Option(None, "--drive", help="the drive the track came from: its plane gives .tum the exact grid yaw, its fixes .mcap the height"),
        points: bool = typer.Option(True, "--points/--no-points", help="also write one point per row with its properties (.geojson, .kml)"),
    ) -> None:
        """Write a track for other tools: GPX, Google Earth KML (coloured by mode), GeoJSON for QGIS, TUM for evo."""
        from rtkdr.export import ExportOptions, export_track, exporter_for

        from rtkdr.io.outputs import atomic_output, output_file

        exporter = exporter_for(output)  # an unknown suffix fails before the track is read
        if not output.is_dir():  # (a directory: export_track's own message names the suffix wanted)
            output_file(output, f"{exporter.name} file")  # writable, before the drive and the track are read
        plane, fixes = None, ()
        if drive is not None:
            from rtkdr.io.drive import load_drive
            from rtkdr.replay import params_for_drive
            from rtkdr.replay.run import plane_for

            d = load_drive(drive)
            plane = plane_for(d, params_for_drive(d))
            fixes = tuple(d.gnss)  # .mcap: the height and its std from the fixes
        t = read_track(track)
        with atomic_output(output, f"{exporter.name} file") as partial:
            res = export_track(t, partial, ExportOptions(plane=plane, points=points, fixes=fixes))
        res = dataclasses.replace(res, path=output)
        skipped = f", {res.n_skipped} rows without a position skipped" if res.n_skipped else ""
        console.print(f"[green]wrote[/] {res.path} ({res.format_name}): {res.n_written} points{skipped}", soft_wrap=True)

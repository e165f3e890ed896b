"""``rtkdr view TRACK... --drive DRIVE -o view.html``: the 2D viewer as one offline HTML file."""

from __future__ import annotations

from pathlib import Path

import typer

from rtkdr.cli.common import console, user_errors

LanesOption = typer.Option(None, "--lanes", "-l", help="lane map: rtkdr-lanes .geojson, Lanelet2 .osm or OpenDRIVE .xodr "
                                                       "(default: DRIVE/lanes.geojson if there is one)")
OriginOption = typer.Option(None, "--origin", help="LAT,LON [deg] of an OpenDRIVE file's x/y origin, if it has no geoReference")


def parse_origin(text: str | None) -> tuple[float | None, float | None]:
    if not text:
        return None, None
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise typer.BadParameter(f"--origin must be LAT,LON in degrees, got {text!r}") from None
    return lat, lon


def resolve_lane_map(lanes: Path | None, drive_folder: Path, origin: str | None):
    """The lane map the user named, else the drive's own lanes.geojson, else None."""
    from rtkdr.viewer.importers import import_lane_map
    from rtkdr.viewer.lanes import drive_lane_map

    path = lanes if lanes is not None else drive_lane_map(drive_folder)
    if path is None:
        return None
    lat, lon = parse_origin(origin)
    return import_lane_map(path, lat, lon)


def track_names(paths: list[Path]) -> list[str]:
    """File stems, made unique with the parent folder where two files share a stem."""
    stems = [p.stem for p in paths]
    return [f"{p.parent.name}/{p.stem}" if stems.count(p.stem) > 1 else p.stem for p in paths]


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def view(
        tracks: list[Path] = typer.Argument(..., help="track CSV(s): the fused track, then optionally another run"),
        drive: Path = typer.Option(..., "--drive", "-d", help="drive folder (reference, GNSS fixes, segments)"),
        out: Path = typer.Option(Path("view.html"), "--out", "-o", help="HTML file to write"),
        lanes: Path = LanesOption,
        origin: str = OriginOption,
        max_points: int = typer.Option(20_000, "--max-points", min=100, help="decimate drawn traces to at most this many points"),
    ) -> None:
        """Write a standalone 2D viewer: plan with lanes, time cursor, lateral error, internal variables."""
        from rich.markup import escape

        from rtkdr.cli.common import err_console, print_reports
        from rtkdr.eval import time_overlap_note
        from rtkdr.io.drive import load_drive
        from rtkdr.io.errors import ReadReport
        from rtkdr.viewer.html import MAX_TRACKS, build_view, lane_match_text, write_view
        from rtkdr.viewer.tracks import default_tracks, track_from_csv

        from rtkdr.io.outputs import atomic_output, output_file

        output_file(out, "viewer HTML")  # checked before the work
        d = load_drive(drive)
        base = default_tracks(d)
        if len(base) + len(tracks) > MAX_TRACKS:
            raise typer.BadParameter(f"at most {MAX_TRACKS - len(base)} track files with this drive "
                                     f"({', '.join(t.name for t in base)} are shown too)", param_hint="TRACKS")
        reports = []
        runs = []
        for k, (path, name) in enumerate(zip(tracks, track_names(tracks))):
            rep = ReadReport(path.name)
            reports.append(rep)
            runs.append(track_from_csv(path, name, "fused" if k == 0 else "other", rep))
            overlap = time_overlap_note(runs[-1].track, d)
            if overlap:
                err_console.print(f"[yellow]warning:[/] {path}: {escape(overlap)}", soft_wrap=True)
        lane_map = resolve_lane_map(lanes, drive, origin)
        v = build_view(d, base + runs, lane_map, max_points)
        with atomic_output(out, "viewer HTML") as partial:
            write_view(partial, d, v)
        print_reports(reports)
        for note in v.notes:
            console.print(f"[dim]{note}[/]")
        if v.lane_matches:
            console.print(f"lane match: {lane_match_text(v.lane_matches)}")
        console.print(f"[green]wrote[/] {out} ({', '.join(v.track_names)}; {out.stat().st_size / 1e6:.1f} MB, works offline)")

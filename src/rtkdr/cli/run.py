"""``rtkdr run DRIVE -o track.csv``: the fused track of a drive."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from rtkdr.cli.common import ParamsOption, SetOption, console, load_params, print_reports, progress_bar, user_errors


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def run(
        drive: Path = typer.Argument(..., help="drive folder (DRIVE_FORMAT.md)"),
        output: Path = typer.Option(Path("track.csv"), "--output", "-o", help="fused track CSV to write"),
        params: Path = ParamsOption,
        set_: list[str] = SetOption,
        calib: Path = typer.Option(None, "--calib", help="start from a calibration saved by a previous run"),
        save_calib: Path = typer.Option(None, "--save-calib", help="write the calibration learned on this drive"),
        faults: list[str] = typer.Option([], "--fault", help="inject a fault first: NAME[@t0:t1][,key=value] (docs/faults.md)"),
    ) -> None:
        """Run the RTK-DR estimator over a drive and write the fused track (with diagnostics)."""
        from rtkdr.io.drive import load_drive
        from rtkdr.io.track import write_track_csv
        from rtkdr.replay import params_for_drive, run_drive

        from rtkdr.io.calib import load_calibration, save_calibration

        base, overrides = load_params(params, set_)
        start = load_calibration(calib) if calib is not None else None
        d = load_drive(drive)
        if faults:
            from rtkdr.faults import apply_faults, parse_fault

            t0, t1 = d.t_range_s
            try:
                d = apply_faults(d, [parse_fault(f, t1 - t0) for f in faults])
            except ValueError as exc:
                raise typer.BadParameter(str(exc), param_hint="--fault") from exc
        p = params_for_drive(d, base, overrides)
        with progress_bar() as bar:
            task = bar.add_task(f"running {d.name}", total=1.0)
            result = run_drive(d, p, calibration=start, progress=lambda f: bar.update(task, completed=f))
        write_track_csv(result.track, output)
        rate = result.n_samples / result.wall_s if result.wall_s > 0 else float("inf")
        console.print(f"[green]wrote[/] {output}: {len(result.track)} rows from {result.n_samples} samples in {result.wall_s:.2f} s ({rate:,.0f} samples/s)")
        for note in result.notes:
            console.print(f"[yellow]note:[/] {note}")
        cal = result.calibration_end
        console.print(
            f"calibration: yaw-rate offset {math.degrees(cal.yaw_offset_rps):+.3f} deg/s, "
            f"mount pitch {math.degrees(cal.mount_pitch_rad):+.2f} deg, wheel scale {cal.wheel_scale:.4f}, "
            f"GNSS latency {cal.gnss_latency_s:+.3f} s" + (f" (started from {calib})" if calib else "")
        )
        if save_calib is not None:
            save_calibration(cal, save_calib, vehicle=str(d.config.get("vehicle", {}).get("model", "")), drive=d.name)
            console.print(f"[green]wrote[/] {save_calib}")
        print_reports(result.read_reports, result.engine_rejections)

"""``rtkdr run DRIVE -o track.csv``: the fused track of a drive, and a summary of what it rests on."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import typer
from rich.markup import escape

from rtkdr.cli.common import (FusionOption, ParamsOption, SetOption, StrictOption, console, fails, load_params, print_reports, progress_bar,
                              settle, user_errors, with_fusion)


def run_summary(result, drive, warnings: tuple[str, ...] = ()):
    """(mode shares, wheel-speed check, every warning): the dr-while-GNSS warning (judged against the drive's
    fixes, rtkdr.replay.summary), the wheel-speed plausibility check (issue 11 point 7), then ``warnings`` (the
    input checks', rtkdr.replay.sanity). Pure: the run decides on them before it writes anything."""
    from rtkdr.eval.plausibility import drive_speed_check
    from rtkdr.replay.summary import mode_shares, track_fixes

    shares = mode_shares(result.track, fixes=track_fixes(drive, result.plane))
    check = drive_speed_check(drive, result.track)
    found = ([shares.warning] if shares.warning else []) + ([f"{check.name}: {check.message}"] if check.message else [])
    return shares, check, [*found, *warnings]


def print_run_summary(shares, check, warnings: list[str]) -> None:
    """Mode shares, the wheel-speed factor when plausible, then each warning of :func:`run_summary`."""
    console.print(shares.line(), soft_wrap=True)
    if not check.message and math.isfinite(check.factor):
        console.print(f"{check.name}: factor {check.factor:.3f} over {check.n_chords} chords (plausible)", soft_wrap=True)
    for text in warnings:
        console.print(f"[yellow]warning:[/] {escape(text)}", soft_wrap=True)


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def run(
        drive: Path = typer.Argument(..., help="drive folder (docs/drive_format.md)"),
        output: Path = typer.Option(Path("track.csv"), "--output", "-o", help="fused track CSV to write"),
        params: Path = ParamsOption,
        set_: list[str] = SetOption,
        fusion: str = FusionOption,
        calib: Path = typer.Option(None, "--calib", help="start from a calibration saved by a previous run"),
        save_calib: Path = typer.Option(None, "--save-calib", help="write the calibration learned on this drive"),
        faults: list[str] = typer.Option([], "--fault", help="inject a fault first: NAME[@t0:t1][,key=value] (docs/faults.md)"),
        smooth: bool = typer.Option(False, "--smooth", help="offline: the causal run, then the factor graph over the whole drive (GTSAM; graph.smoother = rts: the RTS smoother); the track holds the smoothed pose and std"),
        strict: bool = StrictOption,
        accept_conventions: bool = typer.Option(False, "--accept-conventions", help="run even when a sensor convention looks wrong but cannot be decided (rtkdr check; docs/check.md)"),
    ) -> None:
        """Run the RTK-DR estimator over a drive and write the fused track (with diagnostics).

        Exit code 3 when the result cannot be right (one line says why): every fix is fix type 0, GNSS and the wheels share no time, the track has no position, or it lies beyond a physical bound from a self-consistent GNSS for most of the drive (README "Exit codes"). A stream starting or ending long before the others is a warning; with --strict every warning is exit 3.
        """
        from rtkdr.io.calib import CalibrationStd, load_calibration, save_calibration
        from rtkdr.io.drive import load_drive
        from rtkdr.io.outputs import atomic_output, output_file
        from rtkdr.io.track import write_track_csv
        from rtkdr.replay import params_for_drive, run_drive
        from rtkdr.replay import sanity

        output_file(output, "track CSV")  # before any work: a directory or a file in the way is one clear line
        if save_calib is not None:
            output_file(save_calib, "calibration file")
        base, overrides = load_params(params, with_fusion(set_, fusion))
        start = load_calibration(calib) if calib is not None else None
        d = load_drive(drive)
        # --- issue 26.1: sensor conventions (rtkdr check, docs/check.md): high-confidence fixes applied and said;
        # one that looks wrong but cannot be decided is exit 2 before the work, unless --accept-conventions
        from rtkdr.cli.check import conventions_for_run

        d = conventions_for_run(d, accept_conventions)
        # --- end issue 26.1
        # issue 26.2: an input whose result cannot be right is exit 3 before the work (the drive as loaded, before faults)
        found = sanity.drive_findings(d)
        settle([f.message for f in sanity.errors(found)], [f.message for f in sanity.warnings(found)], strict, f"no track written ({output})")
        if faults:
            from rtkdr.faults import apply_faults, parse_fault

            t0, t1 = d.t_range_s
            try:
                parsed = [parse_fault(f, t1 - t0) for f in faults]
                outside = sanity.fault_findings(parsed, t1 - t0)
                if sanity.errors(outside):
                    raise ValueError(sanity.errors(outside)[0].message)
                found += outside
                d = apply_faults(d, parsed)
            except ValueError as exc:
                raise typer.BadParameter(str(exc), param_hint="--fault") from exc
            settle([], [f.message for f in sanity.warnings(outside)], strict, f"no track written ({output})")
        p = params_for_drive(d, base, overrides)
        if smooth and p.graph.smoother == "rts" and p.fusion.method != "ekf":
            raise typer.BadParameter(f"the smoother needs the Kalman fusion; fusion.method is {p.fusion.method!r}", param_hint="--smooth")
        with progress_bar() as bar:
            task = bar.add_task(f"running {d.name}", total=1.0)
            result = run_drive(d, p, calibration=start, progress=lambda f: bar.update(task, completed=f), smooth=smooth)
        track = dataclasses.replace(result.track, injected_faults=tuple(faults)) if faults else result.track
        # the verdict on the track in memory, before anything is written: a result that cannot be right (exit 3,
        # or a warning under --strict) leaves no track file behind, and no calibration learned from it
        shares, speed_check, warned = run_summary(result, d, tuple(f.message for f in sanity.warnings(found)))
        wrong = [f.message for f in sanity.track_findings(d, result.track, result.plane, result.engine_rejections)]
        bad = fails(wrong, warned, strict)
        if not bad:
            with atomic_output(output, "track CSV") as partial:  # the disk may fill up meanwhile: one line, no truncated file
                write_track_csv(track, partial)
            rate = result.n_samples / result.wall_s if result.wall_s > 0 else float("inf")
            console.print(f"[green]wrote[/] {output}: {len(result.track)} rows from {result.n_samples} samples in {result.wall_s:.2f} s ({rate:,.0f} samples/s)", soft_wrap=True)
        for note in result.notes:
            console.print(f"[yellow]note:[/] {escape(note)}", soft_wrap=True)
        print_run_summary(shares, speed_check, warned)
        cal = result.calibration_end
        console.print(
            f"calibration: yaw-rate offset {math.degrees(cal.yaw_offset_rps):+.3f} deg/s, "
            f"mount pitch {math.degrees(cal.mount_pitch_rad):+.2f} deg, wheel scale {cal.wheel_scale:.4f}, "
            f"GNSS latency {cal.gnss_latency_s:+.3f} s" + (f" (started from {calib})" if calib else ""), soft_wrap=True,
        )
        if save_calib is not None and not bad:
            with atomic_output(save_calib, "calibration file") as partial:
                save_calibration(cal, partial, vehicle=str(d.config.get("vehicle", {}).get("model", "")), drive=d.name,
                                 std=CalibrationStd(*result.calibration_end_std))  # its confidence, as live saves it
            console.print(f"[green]wrote[/] {save_calib}")
        print_reports(result.read_reports, result.engine_rejections)
        unwritten = f"no track written ({output})" + (f" and no calibration ({save_calib})" if save_calib is not None else "")
        settle(wrong, warned, strict, unwritten)  # last: the summary above says what the track rests on

"""``rtkdr demo``: run + eval + plot on the bundled real drive, written to ./rtkdr-demo/."""

from __future__ import annotations

from pathlib import Path

import typer

from rtkdr.cli.common import console, user_errors

DEMO_OUTAGE_S = 30.0


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def demo(out: Path = typer.Option(Path("rtkdr-demo"), "--out", "-o", help="folder for the demo's outputs")) -> None:
        """Run the estimator on the bundled comma2k19 drive, evaluate it, and write the report."""
        from rtkdr.cli.eval_cmd import print_evaluation
        from rtkdr.data import COMMA2K19_DRIVE
        from rtkdr.eval import evaluate_drive, rtk_only_track
        from rtkdr.eval.report import metric_rows, plot_lateral, write_json
        from rtkdr.faults import mid_gnss_outage
        from rtkdr.io.drive import load_drive
        from rtkdr.io.track import write_track_csv
        from rtkdr.replay import run_drive
        from rtkdr.viewer.report import write_report

        out.mkdir(parents=True, exist_ok=True)
        drive = load_drive(COMMA2K19_DRIVE)
        console.print(f"[bold]{drive.name}[/]: {drive.config.get('description', '')}")
        sections = []
        first_run = None
        for label, d in (("as recorded", drive), (f"{DEMO_OUTAGE_S:.0f} s GNSS outage mid-drive", mid_gnss_outage(drive, DEMO_OUTAGE_S))):
            stem = "track" if d is drive else "track_outage"
            result = run_drive(d)
            first_run = first_run if d is not drive else result  # the as-recorded run, for the report
            write_track_csv(result.track, out / f"{stem}.csv")
            ev = evaluate_drive(result.track, d)
            write_json(ev, out / f"{stem}_metrics.json")
            plot_lateral(result.track, d, rtk_only_track(d), out / f"{stem}_lateral.png", title=f"{d.name} ({label}): lateral error")
            console.rule(label)
            print_evaluation(ev)
            rows = "\n".join(f"| {a} | {b} | {c} |" for a, b, c in metric_rows(ev))
            sections.append(f"## {label}\n\n![lateral error]({stem}_lateral.png)\n\n| metric | RTK only | RTK+DR |\n|---|---:|---:|\n{rows}\n")
        (out / "summary.md").write_text(f"# rtkdr demo: {drive.name}\n\n{drive.config.get('description', '')}\n\n" + "\n".join(sections))
        write_report(drive, first_run.track, out / "report.html", run=first_run)
        console.print(f"[green]wrote[/] {out}/: track.csv, track_outage.csv, *_metrics.json, *_lateral.png, summary.md, report.html")

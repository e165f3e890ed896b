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
        """Run the estimator on the bundled comma2k19 drive with and without a GNSS outage (and the outage smoothed offline); evaluate each; write the report."""
        from rtkdr.cli.eval_cmd import print_evaluation
        from rtkdr.data import COMMA2K19_DRIVE
        from rtkdr.eval import evaluate_drive, fused_name, rtk_only_track
        from rtkdr.eval.report import header, metric_rows, plot_lateral, plot_outage_drift, table_caption, write_json
        from rtkdr.faults import mid_gnss_outage
        from rtkdr.io.drive import load_drive
        from rtkdr.io.outputs import atomic_folder, atomic_path, output_folder
        from rtkdr.io.track import write_track_csv
        from rtkdr.replay import run_drive
        from rtkdr.viewer.report import comparison_report_html

        output_folder(out, "demo folder")
        drive = load_drive(COMMA2K19_DRIVE)
        console.print(f"[bold]{drive.name}[/]: {drive.config.get('description', '')}", soft_wrap=True)
        outage = mid_gnss_outage(drive, DEMO_OUTAGE_S)
        # the outage first: it is what dead reckoning is for
        cases = ((f"{DEMO_OUTAGE_S:.0f} s GNSS outage mid-drive", outage, "track_outage", False),
                 (f"{DEMO_OUTAGE_S:.0f} s GNSS outage, smoothed offline (rtkdr run --smooth)", outage, "track_outage_smoothed", True),
                 ("as recorded", drive, "track", False))
        # a disk that fills up meanwhile: one line naming the file; no partial file, and the folder as it was
        with atomic_folder(out, "demo folder"):
            sections, runs = [], []
            for label, d, stem, smooth in cases:
                result = run_drive(d, smooth=smooth)
                runs.append((label, d, result))
                ev = evaluate_drive(result.track, d)
                with atomic_path(out / f"{stem}.csv") as partial:
                    write_track_csv(result.track, partial)
                with atomic_path(out / f"{stem}_metrics.json") as partial:
                    write_json(ev, partial)
                with atomic_path(out / f"{stem}_lateral.png") as partial:
                    plot_lateral(result.track, d, rtk_only_track(d), partial, title=f"{d.name} ({label}): lateral error")
                console.rule(label)
                print_evaluation(ev)
                h = header(ev)
                rows = "\n".join(f"| {a} | {b} | {c} |" for a, b, c in metric_rows(ev))
                sections.append(f"## {label}\n\n{table_caption(ev)}\n\n![lateral error]({stem}_lateral.png)\n\n"
                                f"| {h[0]} | {h[1]} | {h[2]} |\n|---|---:|---:|\n{rows}\n")
            drift = "## Dead-reckoning drift through the outage\n\n![horizontal error, both runs](drift.png)\n"
            with atomic_path(out / "drift.png") as partial:
                plot_outage_drift([(f"{fused_name(d)} ({label})", r.track) for label, d, r in runs], outage, partial)
            with atomic_path(out / "summary.md") as partial:
                partial.write_text(f"# rtkdr demo: {drive.name}\n\n{drive.config.get('description', '')}\n\n{drift}\n" + "\n".join(sections))
            with atomic_path(out / "report.html") as partial:
                partial.write_text(comparison_report_html(runs), encoding="utf-8")
        console.print(f"[green]wrote[/] {out}/: track_outage.csv, track.csv, track_outage_smoothed.csv, *_metrics.json, *_lateral.png, drift.png, summary.md, report.html", soft_wrap=True)

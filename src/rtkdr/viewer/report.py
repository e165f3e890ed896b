"""The HTML report of one drive: one standalone, offline file.

Sections: the drive (description, sources, streams, segments); metrics (the
GNSS-only baseline beside the fused track on the same epochs, both named after the drive's fixes, from
:func:`rtkdr.eval.report.metric_rows`, and per segment); what was read and skipped (the drive's ReadReports, the
estimator's rejections); the lateral-error PNG (embedded as a data URI); the
lane match with a lane map; and the viewer (:mod:`rtkdr.viewer.html`) in the
same page.
"""

from __future__ import annotations

import base64
import html as html_lib
import math
import tempfile
from datetime import datetime, timezone
from pathlib import Path

from rtkdr import __version__
from rtkdr.eval import evaluate_drive, fused_name, rtk_only_track
from rtkdr.eval.metrics import SegmentMetrics
from rtkdr.eval.report import fmt, header, metric_rows, plot_lateral, plot_outage_drift, table_caption
from rtkdr.io.drive import Drive
from rtkdr.io.track import Track
from rtkdr.replay import RunResult, run_drive
from rtkdr.viewer.html import MAX_POINTS, MAX_TRACKS, View, build_view, lane_match_text, page_html
from rtkdr.viewer.lanes import LaneMap
from rtkdr.viewer.tracks import ViewTrack, default_tracks, run_track

esc = html_lib.escape

REPORT_CSS = """
body { font-family: system-ui, sans-serif; font-size: 14px; color: #222; }
table.grid { border-collapse: collapse; margin: 6px 0 14px 0; }
table.grid th, table.grid td { border: 1px solid #ccc; padding: 3px 8px; }
table.grid td.num { text-align: right; font-family: ui-monospace, monospace; }
table.grid th { background: #f4f4f4; text-align: left; }
.dim { color: #777; }
.warning { color: #a60; }
"""


def _table(header: list[str], rows: list[list[str]], numeric_from: int = 1, table_id: str = "") -> str:
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f'<td class="{"num" if i >= numeric_from else ""}">{esc(c)}</td>' for i, c in enumerate(r)) + "</tr>"
        for r in rows
    )
    ident = f' id="{table_id}"' if table_id else ""
    return f'<table class="grid"{ident}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _utc(t_s: float) -> str:
    return datetime.fromtimestamp(t_s, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC") if math.isfinite(t_s) and t_s > 1e8 else f"{t_s:.3f} s"


def _drive_section(drive: Drive) -> str:
    t0, t1 = drive.t_range_s
    streams = [["GNSS fixes", str(len(drive.gnss))], ["wheel-speed samples", str(len(drive.wheels))],
               ["yaw-rate samples", str(len(drive.yaw_rate))], ["IMU samples", str(len(drive.imu))],
               ["reference epochs", str(len(drive.reference.t_s)) if drive.reference is not None else "none"]]
    segs = [[s.label, f"{s.t_start_s - t0:.1f}", f"{s.t_end_s - t0:.1f}", f"{s.t_end_s - s.t_start_s:.1f}"] for s in drive.segments]
    return f"""
<section id="drive"><h2>Drive</h2>
<p><b>{esc(drive.name)}</b>: {esc(str(drive.config.get("description", "")))}</p>
<p class="dim">folder {esc(str(drive.folder))} &middot; {esc(_utc(t0))} to {esc(_utc(t1))} ({t1 - t0:.1f} s) &middot;
sources: {esc(", ".join(drive.sources) or "none")}</p>
{_table(["stream", "records"], streams)}
{_table(["segment", "start [s]", "end [s]", "duration [s]"], segs) if segs else '<p class="dim">no segments.csv</p>'}
</section>"""


def _segment_rows(rtk: dict[str, SegmentMetrics], fused: dict[str, SegmentMetrics], baseline: str, fused_as: str) -> list[list[str]]:
    rows = []
    for label in sorted(set(rtk) | set(fused)):
        for name, m in ((baseline, rtk.get(label)), (fused_as, fused.get(label))):
            if m is None:
                rows.append([label, name, "-", "-", "-", "-", "-", "-"])
                continue
            rows.append([label, name, str(m.n_epochs), fmt(100.0 * m.coverage, "{:.1f}"), fmt(m.lateral.mean_m, "{:.3f}"),
                         fmt(m.lateral.rms_m, "{:.3f}"), fmt(m.lateral.max_m, "{:.3f}"), fmt(m.horizontal.rms_m, "{:.3f}")])
    return rows


def _reads_section(drive: Drive, run: RunResult | None) -> str:
    rows = []
    for rep in drive.reports:
        records = ", ".join(f"{k} {v}" for k, v in sorted(rep.records.items())) or "-"
        if rep.rejected:
            for reason, n in sorted(rep.rejected.items(), key=lambda kv: -kv[1]):
                ex = ", ".join(rep.examples.get(reason, []))
                rows.append([rep.source, records, reason + (f" (e.g. {ex})" if ex else ""), str(n)])
        else:
            rows.append([rep.source, records, "-", "0"])
    notes = [n for rep in drive.reports for n in rep.notes]
    out = ["<section id=\"reads\"><h2>What was read and what was skipped</h2>",
           _table(["source", "records", "skipped: reason", "skipped"], rows, numeric_from=3, table_id="read-reports")]
    if notes:
        out.append("<ul>" + "".join(f"<li>{esc(n)}</li>" for n in notes) + "</ul>")
    if run is None:
        out.append('<p class="dim">Estimator rejections: not known for a given track (the report only counts them when it runs the estimator).</p>')
    else:
        rej = [[reason, str(n)] for reason, n in sorted(run.engine_rejections.items(), key=lambda kv: -kv[1])]
        out.append("<h3>Estimator: samples ignored / GNSS fixes not applied</h3>")
        out.append(_table(["reason", "count"], rej, table_id="engine-rejections") if rej else "<p>none</p>")
        out.append(_run_summary_html(drive, run))
        out.append(f'<p class="dim">{run.n_samples} samples in {run.wall_s:.2f} s; plane {esc(run.plane.description)}; '
                   + esc("; ".join(run.notes)) + "</p>")
    out.append("</section>")
    return "\n".join(out)


def _run_summary_html(drive: Drive, run: RunResult) -> str:
    """What ``rtkdr run`` prints after a run: row shares by mode, the dr-while-GNSS warning, the wheel-speed check."""
    from rtkdr.eval.plausibility import drive_speed_check
    from rtkdr.replay.summary import mode_shares, track_fixes

    shares = mode_shares(run.track, fixes=track_fixes(drive, run.plane))  # as rtkdr run judges it
    check = drive_speed_check(drive, run.track)
    parts = [f'<p id="run-summary">{esc(shares.line())}</p>']
    for text in (shares.warning, check.message and f"{check.name}: {check.message}"):
        if text:
            parts.append(f'<p class="warning"><b>warning:</b> {esc(text)}</p>')
    if check.message is None and math.isfinite(check.factor):
        parts.append(f'<p class="dim">{esc(check.name)}: factor {check.factor:.3f} over {check.n_chords} chords (plausible)</p>')
    return "\n".join(parts)


def lateral_png_data_uri(track: Track, drive: Drive) -> str:
    """The lateral-error PNG of :func:`rtkdr.eval.report.plot_lateral` as a base64 data URI."""
    with tempfile.TemporaryDirectory(prefix="rtkdr-report-") as tmp:
        png = Path(tmp) / "lateral.png"
        plot_lateral(track, drive, rtk_only_track(drive), png)
        return "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode("ascii")


def drift_png_data_uri(runs: list[tuple[str, Track]], drive: Drive) -> str:
    """:func:`rtkdr.eval.report.plot_outage_drift` as a base64 data URI."""
    with tempfile.TemporaryDirectory(prefix="rtkdr-report-") as tmp:
        png = Path(tmp) / "drift.png"
        plot_outage_drift(runs, drive, png)
        return "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode("ascii")


def _notes_html(ev) -> str:
    return "".join(f'<p class="warning"><b>warning:</b> {esc(n)}</p>' for n in ev.notes if "overlap" in n or "unfaulted" in n)


def _metrics_block(label: str, drive: Drive, track: Track, block_id: str) -> str:
    ev = evaluate_drive(track, drive)
    return f"""<section id="{block_id}"><h2>{esc(label)}</h2>
{_notes_html(ev)}<p>{esc(table_caption(ev))}</p>
{_table(list(header(ev)), [list(r) for r in metric_rows(ev)], table_id=block_id + "-metrics")}
</section>"""


def comparison_report_html(runs: list[tuple[str, Drive, RunResult]], lane_map: LaneMap | None = None, max_points: int = MAX_POINTS) -> str:
    """One page for several runs of the same drive (``make demo``: the outage run first, then as recorded).

    Each run gets its metrics table (its own drive: the outage run is scored
    against the drive with the outage); one plot shows the horizontal error of
    every run and of the first run's GNSS-only baseline with the outage
    shaded, so the dead-reckoning drift is visible at a glance; the viewer
    shows the first runs on the first run's drive (4 positions at most, the reference and GNSS-only included).
    """
    first_label, first_drive, first_run = runs[0]
    blocks = "\n".join(_metrics_block(label, d, r.track, f"run-{k}") for k, (label, d, r) in enumerate(runs))
    drift = drift_png_data_uri([(f"{fused_name(d)} ({label})", r.track) for label, d, r in runs], first_drive)
    tracks = [run_track(r.track, f"{fused_name(d)} ({label})", "fused" if k == 0 else "other") for k, (label, d, r) in enumerate(runs)]
    shown = default_tracks(first_drive, tracks)
    while len(shown) > MAX_TRACKS and len(tracks) > 1:  # the viewer shows 4 positions at once: the first runs
        tracks = tracks[:-1]
        shown = default_tracks(first_drive, tracks)
    view = build_view(first_drive, shown, lane_map, max_points)
    body = f"""<style>{REPORT_CSS}</style>
<h1>rtkdr report: {esc(first_drive.name)}</h1>
<p class="dim">rtkdr {esc(__version__)} &middot; runs: {esc(", ".join(label for label, _, _ in runs))}</p>
{_drive_section(first_drive)}
<section id="drift"><h2>Dead-reckoning drift through the outage</h2>
<img id="drift-png" alt="horizontal error against distance, every run, outage shaded" style="max-width: 100%;" src="{drift}">
</section>
{blocks}
{_reads_section(first_drive, first_run)}
<section id="viewer"><h2>Viewer</h2>
{view.body_html}
</section>"""
    return page_html(f"rtkdr report: {first_drive.name}", body)


def report_html(
    drive: Drive,
    track: Track | None = None,
    lane_map: LaneMap | None = None,
    run: RunResult | None = None,
    track_view: ViewTrack | None = None,
    max_points: int = MAX_POINTS,
) -> tuple[str, View]:
    """The report page and its viewer. No ``track``: the estimator is run first (``run_drive``).

    ``track_view`` describes a track read from a file (which columns it really
    has); without it ``track`` is taken as the estimator's own output.
    """
    if track is None:
        run = run if run is not None else run_drive(drive)
        track = run.track
    fused = track_view if track_view is not None else run_track(track, fused_name(drive))
    ev = evaluate_drive(track, drive)
    view = build_view(drive, default_tracks(drive, [fused]), lane_map, max_points)
    metrics = _table(list(header(ev)), [list(r) for r in metric_rows(ev)], table_id="metrics")
    seg_rows = _segment_rows(ev.rtk_only.segments, ev.fused.segments, ev.baseline_name, ev.fused_name)
    segments = (_table(["segment", "track", "epochs", "coverage [%]", "lateral mean [m]", "lateral RMS [m]", "lateral max [m]",
                        "horizontal RMS [m]"], seg_rows, numeric_from=2, table_id="segment-metrics") if seg_rows else "<p>no segments</p>")
    lanes = ""
    if lane_map is not None:
        text = lane_match_text(view.lane_matches) if view.lane_matches else "no reference: lane match not computed"
        lanes = (f'<section id="lanes-report"><h2>Lane match</h2><p>Lane map: {esc(lane_map.source)} ({len(lane_map.lanes)} lanes). '
                 f"As the paper checked its reference against its HD map: the share of reference epochs in a lane at which the "
                 f"track is in the reference's lane.</p><p id=\"lane-match-rate\">{esc(text)}</p></section>")
    body = f"""<style>{REPORT_CSS}</style>
<h1>rtkdr report: {esc(drive.name)}</h1>
<p class="dim">rtkdr {esc(__version__)} &middot; track: {esc(fused.name)}
{"(run by this report)" if run is not None else "(given)"}</p>
{_drive_section(drive)}
<section id="metrics-section"><h2>Metrics against the reference</h2>
{_notes_html(ev)}<p>{esc(table_caption(ev))}</p>
{metrics}
<h3>Per segment</h3>
{segments}
<img id="lateral-png" alt="lateral error against distance" style="max-width: 100%;" src="{lateral_png_data_uri(track, drive)}">
</section>
{lanes}
{_reads_section(drive, run)}
<section id="viewer"><h2>Viewer</h2>
{view.body_html}
</section>"""
    return page_html(f"rtkdr report: {drive.name}", body), view


def write_report(
    drive: Drive,
    track: Track | None,
    path: str | Path,
    lane_map: LaneMap | None = None,
    run: RunResult | None = None,
    track_view: ViewTrack | None = None,
) -> Path:
    """Write the report of ``drive`` (and ``track``, or a fresh run) to ``path``; the drive's own
    ``lanes.geojson`` is used when no ``lane_map`` is given."""
    from rtkdr.viewer.lanes import drive_lane_map, load_lane_map

    if lane_map is None:
        own = drive_lane_map(drive.folder)
        lane_map = load_lane_map(own) if own is not None else None
    page, _ = report_html(drive, track, lane_map, run, track_view)
    from rtkdr.io.outputs import output_file

    path = output_file(path, "report HTML")
    path.write_text(page, encoding="utf-8")
    return path

"""``rtkdr info DRIVE``: what is in a drive folder (streams, rates, gaps, fix quality, rejections)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import typer
from rich import box
from rich.markup import escape
from rich.table import Table

from rtkdr.cli.common import console, user_errors


def _num(v: float, fmt: str) -> str:
    return format(v, fmt) if math.isfinite(v) else "-"


def _print_streams(inv) -> None:
    from rtkdr.io.inventory import STREAMS

    # one UTC date for the whole drive (the usual case): it goes in the title, the columns keep the time of day;
    # streams of different days (GNSS from another day) show date and time, which may wrap at the space between
    # them: no_wrap would cut every column short exactly when the dates are what the reader must see
    dates = {x[:10] for st in inv.streams for x in (st.start_utc, st.end_utc)}
    one_day = len(dates) == 1
    clock = (lambda iso: iso[11:]) if one_day else (lambda iso: iso.replace("T", " ").removesuffix("Z"))
    t = Table(title="streams" + (f" (UTC, {dates.pop()})" if one_day else " (UTC)"), title_justify="left", box=box.SIMPLE_HEAD)
    for col, just in (("stream", "left"), ("records", "right"), ("rate Hz", "right"), ("duration s", "right"),
                      ("start", "left"), ("end", "left")):
        t.add_column(col, justify=just, no_wrap=one_day or col not in ("start", "end"))
    for st in inv.streams:
        t.add_row(st.name, str(st.n), _num(st.rate_hz, ".2f"), _num(st.duration_s, ".2f"), clock(st.start_utc), clock(st.end_utc))
    absent = [n for n in STREAMS if inv.stream(n) is None]
    if absent:
        t.caption = f"absent: {', '.join(absent)}"
    console.print(t)

    t = Table(title="time checks", title_justify="left", box=box.SIMPLE_HEAD)
    for col in ("stream", "gap over s", "gaps", "largest gap s", "out of order", "duplicate stamps", "jumps"):
        t.add_column(col, justify="left" if col == "stream" else "right")
    for st in inv.streams:
        t.add_row(st.name + (" *" if st.recorded_order else ""), _num(st.gap_threshold_s, ".3f"), str(st.n_gaps),
                  _num(st.max_gap_s, ".3f"), str(st.n_out_of_order), str(st.n_duplicates), str(st.n_jumps))
    if any(s.recorded_order for s in inv.streams):
        t.caption = "* from raw logs: order counts as recorded (before sorting, de-duplication)"
    console.print(t)


def print_inventory(inv) -> None:
    """The inventory as rich tables (what a user reads before running a drive)."""
    from rtkdr.io.inventory import RAW_SUMMARY_SOURCE

    console.print(f"[bold]{escape(inv.name)}[/]  ({escape(inv.folder)})")
    if inv.description:
        console.print(f"[dim]{escape(inv.description)}[/]")
    if not inv.streams:
        console.print("[yellow]no streams: no table or raw log with records[/]")
    else:
        _print_streams(inv)

    q = inv.gnss_quality
    if q is not None:
        t = Table(title="GNSS fix quality", title_justify="left", box=box.SIMPLE_HEAD)
        for col, just in (("code", "right"), ("fix", "left"), ("epochs", "right"), ("share", "right")):
            t.add_column(col, justify=just)
        for f in q.fixes:
            t.add_row(str(f.code), f.name, str(f.count), f"{100 * f.share:.1f} %")
        console.print(t)
        console.print(f"GNSS h_std median {q.h_std_median_m:.3f} m ({q.n_h_std} of {sum(f.count for f in q.fixes)} epochs give one)"
                      if q.n_h_std else "GNSS h_std: none from the receiver")

    w = inv.wheels
    if w is not None:
        forms = ", ".join(f"{form} ({n})" for form, n in w.forms)
        console.print(f"wheels: form {forms}; reverse {w.n_reverse} records ({100 * w.reverse_share:.1f} %)")
    if inv.segments:
        console.print("segments: " + ", ".join(f"{escape(lab)} x{n} ({dur:.1f} s)" for lab, n, dur in inv.segments))

    used_for: dict[str, list[str]] = {}
    for st in inv.streams:
        for src in st.sources:
            used_for.setdefault(src, []).append(st.name)
    if inv.segments:
        used_for["segments.csv"] = ["segments"]
    t = Table(title="sources read", title_justify="left", box=box.SIMPLE_HEAD)
    for col, just in (("source", "left"), ("records", "left"), ("rejected", "right"), ("stream from it", "left")):
        t.add_column(col, justify=just)
    for r in inv.reads:
        used = ", ".join(used_for.get(r.source, [])) or ("(sorting, duplicates)" if r.source == RAW_SUMMARY_SOURCE else "-")
        t.add_row(escape(r.source), ", ".join(f"{k} {n}" for k, n in r.records) or "nothing", str(r.n_rejected), used)
    console.print(t)

    if inv.rejections:
        t = Table(title=f"rejected records ({inv.n_rejected})", title_justify="left", box=box.SIMPLE_HEAD)
        for col, just in (("source", "left"), ("reason", "left"), ("count", "right"), ("examples", "left")):
            t.add_column(col, justify=just)
        for r in inv.rejections:
            t.add_row(escape(r.source), escape(r.reason), str(r.count), escape(", ".join(r.examples)))
        console.print(t)
    else:
        console.print("rejected records: none")

    for r in inv.reads:
        for note in r.notes:
            console.print(f"[dim]read note:[/] {escape(note)}", soft_wrap=True)
    for note in inv.notes:
        console.print(f"[yellow]note:[/] {escape(note)}", soft_wrap=True)
    for text in input_warnings(inv):
        console.print(f"[yellow]warning:[/] {escape(text)}", soft_wrap=True)


def input_warnings(inv) -> list[str]:
    """What `rtkdr run` would stop on or warn about, from the inventory (rtkdr.replay.sanity): every fix fix=0,
    GNSS and the wheels without a common time, a stream starting or ending long before the others."""
    from rtkdr.core.types import Fix
    from rtkdr.replay.sanity import input_findings, inventory_spans

    q = inv.gnss_quality
    n_fixes = sum(f.count for f in q.fixes) if q is not None else 0
    n_no_fix = sum(f.count for f in q.fixes if f.code == Fix.NONE) if q is not None else 0
    return [f.message + (" (`rtkdr run` stops on this, exit 3)" if f.is_error else "")
            for f in input_findings(inventory_spans(inv), n_fixes=n_fixes, n_no_fix=n_no_fix)]


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def info(
        drive: Path = typer.Argument(..., help="drive folder (docs/drive_format.md: CSV tables and/or raw logs)"),
        json_out: Path = typer.Option(None, "--json", help="also write the inventory as JSON to this file"),
    ) -> None:
        """Show what a drive folder holds: streams, rates, gaps, GNSS fix quality, rejected records."""
        from rtkdr.io.inventory import inventory
        from rtkdr.io.outputs import atomic_output, output_file

        if json_out is not None:
            output_file(json_out, "inventory JSON")  # writable, before the drive is read
        inv = inventory(drive)
        print_inventory(inv)
        if json_out is not None:
            data = {**inv.to_json(), "warnings": input_warnings(inv)}
            with atomic_output(json_out, "inventory JSON") as partial:
                partial.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
            console.print(f"[green]wrote[/] {escape(str(json_out))}")

"""Why a stream is missing: which files were tried and what each gave (shared by ``rtkdr info`` and ``rtkdr run``)."""

from __future__ import annotations

from pathlib import Path

from rtkdr.io.drive import Drive
from rtkdr.io.errors import ReadReport

WHAT = {"gnss": "GNSS source (gnss.csv or a receiver log)", "wheels": "speed source (wheels.csv or a CAN log with a [can] map)"}
SUMMARY_SOURCE = "streams"  # the raw-log report that sums up sorting, not a file


def _file_note(folder: Path, rep: ReadReport) -> str:
    path = folder / rep.source
    size = path.stat().st_size if path.is_file() else None
    if size == 0:
        return f"{path} is empty (0 bytes)"
    text = f"{path}"
    if size is not None:
        text += f" ({size} bytes)"
    got = ", ".join(f"{k} {v}" for k, v in sorted(rep.records.items()) if v) or "no record"
    text += f" gave {got}"
    if rep.rejected:
        top = ", ".join(f"{k} x{v}" for k, v in rep.rejected.most_common(3))
        text += f"; {rep.n_rejected} lines/records skipped ({top})"
        if size is not None and rep.n_rejected and not rep.records:
            text += ": not a readable log of this kind (binary, or another format?)"
    if rep.notes:  # e.g. the mapped CAN messages all on another bus than drive.toml's channel
        text += " (" + "; ".join(rep.notes) + ")"
    return text


def missing_stream_message(drive: Drive, stream: str) -> str:
    """One line: no ``stream`` source, and for every file that could have given it, what it gave."""
    # the stream's own table, and every raw log (any of them could have given it); other tables could not
    tried = [
        rep for rep in drive.reports
        if rep.source != SUMMARY_SOURCE and rep.records.get(stream, 0) == 0
        and (Path(rep.source).stem == stream or not rep.source.endswith((".csv", ".parquet")))
    ]
    msg = f"{drive.folder}: no {WHAT.get(stream, stream)}"
    if tried:
        msg += "; tried " + "; ".join(_file_note(drive.folder, r) for r in tried)
    else:
        msg += f"; no {stream}.csv and no raw log in the folder (docs/drive_format.md, docs/readers.md)"
    return msg

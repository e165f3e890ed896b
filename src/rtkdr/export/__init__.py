"""Export a fused track to the formats other tools read, chosen by the file's suffix.

``EXPORTERS`` maps a suffix (``".gpx"``) to an :class:`Exporter`. Every module
of this package that defines a module-level ``EXPORTER`` is registered, so a new
format is one new module (e.g. ``mcap.py``) and no edit here. A format module
must import its optional third-party packages inside ``write`` so that listing
the formats never needs them.

Rows without a position (``mode`` init, nan lat/lon) are not written; every
exporter returns how many rows it wrote and how many it skipped.
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

from rtkdr.export.base import Exporter, ExportError, ExportOptions, ExportResult, has_position
from rtkdr.io.track import Track


def _discover() -> dict[str, Exporter]:
    found: dict[str, Exporter] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        exporter = getattr(module, "EXPORTER", None)
        if isinstance(exporter, Exporter):
            found[exporter.suffix.lower()] = exporter
    return found


EXPORTERS: dict[str, Exporter] = _discover()


def exporter_for(path: str | Path) -> Exporter:
    suffix = Path(path).suffix.lower()
    if suffix not in EXPORTERS:
        known = ", ".join(sorted(EXPORTERS))
        raise ExportError(f"{path}: no exporter for suffix '{suffix or '(none)'}'; known: {known}")
    return EXPORTERS[suffix]


def export_track(track: Track, path: str | Path, options: ExportOptions | None = None) -> ExportResult:
    """Write ``track`` to ``path`` in the format its suffix names; parent folders are created."""
    path = Path(path)
    exporter = exporter_for(path)
    if path.is_dir():
        raise ExportError(f"{path} is a directory; give a file name ending in {exporter.suffix}")
    ok = has_position(track)
    if not ok.any():
        raise ExportError(f"the track has no row with a position ({len(track)} rows, all without lat/lon): nothing to export")
    path.parent.mkdir(parents=True, exist_ok=True)
    n = exporter.write(track, path, options or ExportOptions())
    return ExportResult(path=path, format_name=exporter.name, n_written=n, n_skipped=len(track) - n)


__all__ = ["EXPORTERS", "ExportError", "ExportOptions", "ExportResult", "Exporter", "export_track", "exporter_for", "has_position"]

"""Output paths: a file the user names is checked before any work, and its folder is created.

Every writer that takes a user's path goes through :func:`output_file` (or
:func:`output_folder`), so ``-o /tmp`` (a directory) or ``--plot
missing/dir/x.png`` give one clear message or just work, never a traceback.
"""

from __future__ import annotations

from pathlib import Path


class OutputPathError(ValueError):
    """A path given for an output cannot be written (a directory where a file is wanted, a file in the way)."""


def output_file(path: str | Path, what: str = "output") -> Path:
    """``path`` as a file to write: an error if it is a directory; its parent folders are created."""
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"{path} is a directory; the {what} needs a file name (e.g. {path / _example(what)})")
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise OutputPathError(f"{path}: {parent} is a file, not a folder, so the {what} cannot be written there")
    _make_folder(parent, f"{path}: cannot create the folder for the {what}")
    return path


def output_folder(path: str | Path, what: str = "output folder") -> Path:
    """``path`` as a folder to write into: an error if it is a file; created with its parents."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{path} is a file; the {what} must be a folder")
    _make_folder(path, f"{path}: cannot create the {what}")
    return path


def _make_folder(folder: Path, failure: str) -> None:
    """mkdir -p, a failure (a file on the way) as an OutputPathError starting with ``failure``."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise OutputPathError(f"{failure}: {exc}") from exc


def _example(what: str) -> str:
    w = what.lower()
    for key, name in (("csv", "track.csv"), ("json", "metrics.json"), ("png", "plot.png"), ("plot", "plot.png"),
                      ("html", "report.html"), ("report", "report.html"), ("calib", "car.json"), ("trace", "trace.parquet")):
        if key in w:
            return name
    return "out"

"""What every subcommand shares: parameter loading, friendly errors, console, progress."""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any, Callable

from typing import TYPE_CHECKING

import typer
from rich.console import Console
from rich.markup import escape

if TYPE_CHECKING:
    from rich.progress import Progress

    from rtkdr.core.config import Params
    from rtkdr.io.errors import ReadReport

# Everything past typer and rich is imported where it is used: `rtkdr --help` and the start of a run
# must not pay for numpy's, pyproj's or the estimator's import (tests/test_startup.py).
console = Console()
err_console = Console(stderr=True)


def user_error_types() -> tuple[type[Exception], ...]:
    """The exceptions that are the user's to fix: one red line, exit code 2."""
    from rtkdr.core.config import ConfigError
    from rtkdr.eval import EvalError
    from rtkdr.export import ExportError
    from rtkdr.io.calib import CalibrationFileError
    from rtkdr.io.errors import DriveFormatError
    from rtkdr.io.outputs import OutputPathError
    from rtkdr.io.projection import ProjectionError
    from rtkdr.replay import RunError

    return (DriveFormatError, ConfigError, ProjectionError, FileNotFoundError, OutputPathError, RunError, EvalError,
            CalibrationFileError, ExportError)

ParamsOption = typer.Option(None, "--params", "-p", help="TOML parameter file (see `rtkdr params --toml`)")
SetOption = typer.Option(None, "--set", "-s", help="override one parameter: key=value, e.g. validation.max_error_m=0.8")
FusionOption = typer.Option(
    None, "--fusion", help="ekf (error-state Kalman filter, the default), paper (the paper's blend, 3.5) or graph (a fixed-lag factor graph on GTSAM, the \\[graph] extra): --set fusion.method=..."
)


def with_fusion(sets: list[str] | None, fusion: str | None) -> list[str] | None:
    """--fusion as the --set it stands for (after the user's own --set, so it wins); a wrong name is the option's error."""
    if not fusion:
        return sets
    from rtkdr.core.ranges import RANGES, range_error

    if range_error("fusion.method", fusion):  # the parameter's own check, worded for the option
        raise typer.BadParameter(f"{fusion!r} is not one of {RANGES['fusion.method']}", param_hint="--fusion")
    return [*(sets or []), f"fusion.method={fusion}"]


def user_errors(fn: Callable) -> Callable:
    """Turn the known user errors into one red line and exit code 2 (no traceback)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            if not isinstance(exc, user_error_types()) and not _is_os_user_error(exc):
                raise
            text = str(exc) if isinstance(exc, user_error_types()) else os_error_text(exc)
            err_console.print(f"[bold red]error:[/] {escape(text)}", soft_wrap=True)
            raise typer.Exit(2) from None

    return wrapper


def _is_os_user_error(exc: Exception) -> bool:
    """Any other OSError is the user's too (a read-only or full disk, no permission): every writer checks its path
    first (rtkdr.io.outputs), this is what is left. A broken pipe (``| head``) is not an error to report."""
    return isinstance(exc, OSError) and not isinstance(exc, BrokenPipeError)


def os_error_text(exc: OSError) -> str:
    """One line naming the path and the cause: "cannot write PATH: no space left on device" (an errno only a
    write gives), else "PATH: permission denied"; without a path, the cause alone."""
    from rtkdr.io.outputs import WRITE_ERRNOS, cause

    if exc.filename is None:
        return cause(exc)
    path = os.fsdecode(exc.filename)
    return f"cannot write {path}: {cause(exc)}" if exc.errno in WRITE_ERRNOS else f"{path}: {cause(exc)}"


def overrides_from(sets: list[str] | None) -> dict[str, Any]:
    from rtkdr.core.config import parse_override

    return dict(parse_override(s) for s in (sets or []))


def load_params(params_file: Path | None, sets: list[str] | None) -> tuple[Params | None, dict[str, Any]]:
    """The user's parameter file (None if not given) and the --set overrides."""
    from rtkdr.core.config import Params

    base = Params.from_toml(params_file) if params_file is not None else None
    overrides = overrides_from(sets)
    (base or Params()).with_overrides(overrides)  # check the keys now, before any work
    return base, overrides


def progress_bar() -> Progress:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(
        TextColumn("[progress.description]{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(), TimeRemainingColumn(), console=err_console, transient=True,
    )


def print_reports(reports: list[ReadReport], engine_rejections: dict[str, int] | None = None) -> None:
    """What was read and what was skipped, and the readers' notes (an ignored column is often a misspelled one):
    nothing is dropped silently."""
    for rep in reports:
        style = "yellow" if rep.rejected else "dim"
        console.print(f"[{style}]{escape(rep.summary())}[/]")
        for note in rep.notes:
            console.print(f"[yellow]note:[/] {escape(note)}", soft_wrap=True)
    if engine_rejections:
        from rich.table import Table as RichTable

        table = RichTable(title="estimator: samples ignored / fixes not applied", title_justify="left")
        table.add_column("reason")
        table.add_column("count", justify="right")
        for reason, n in sorted(engine_rejections.items(), key=lambda kv: -kv[1]):
            table.add_row(reason, str(n))
        console.print(table)


def markup_safe(text: str | None) -> str | None:
    """Help text as rich shows it literally: ``[deg]``, ``NAME[@t0:t1]`` kept (idempotent: an escaped ``\\[`` stays one)."""
    if text is None:
        return None
    return escape(text.replace("\\[", "["))


def escape_all_help(app: typer.Typer) -> None:
    """Make every command's and option's help text markup-safe: rich would eat ``[...]`` as a style tag.

    Run once in main.py after every subcommand has registered, so no module has to remember.
    """
    import inspect

    for cmd in app.registered_commands:
        callback = cmd.callback
        if callback is None:
            continue
        cmd.help = markup_safe(cmd.help if cmd.help is not None else inspect.getdoc(callback))
        for param in inspect.signature(callback).parameters.values():
            info = param.default
            if isinstance(info, (typer.models.OptionInfo, typer.models.ArgumentInfo)) and info.help:
                info.help = markup_safe(info.help)


def read_track(path: Path):
    """A track CSV for a command that reads one (eval, export): its skipped rows and notes are printed, not lost."""
    from rtkdr.io.errors import ReadReport
    from rtkdr.io.track import read_track_csv

    report = ReadReport(Path(path).name)
    track = read_track_csv(path, report)
    if report.rejected or report.notes:
        print_reports([report])
    return track


# Exit codes (README "Exit codes"): 0 a result, 1 a failed benchmark, 2 an input or parameter the user must fix,
# 3 a result that cannot be right (no position, GNSS and wheels from different times, a track far from the GNSS
# or from the reference), and any warning under --strict.
RESULT_EXIT_CODE = 3
StrictOption = typer.Option(False, "--strict", help="treat every warning as an error (exit 3): for CI pipelines")


def fail_result(message: str) -> None:
    """A result that cannot be right: one red line on stderr, exit code 3 (never returns)."""
    err_console.print(f"[bold red]error:[/] {escape(message)}", soft_wrap=True)
    raise typer.Exit(RESULT_EXIT_CODE)


def settle(errors: list[str], warnings: list[str], strict: bool, unwritten: str = "") -> None:
    """Exit 3 on errors (each one red line), or under ``--strict`` on any warning (the warnings were printed already).
    ``unwritten``: what the command did not write because of it (e.g. "no track written (t.csv)"), said last."""
    tail = f"; {unwritten}" if unwritten else ""
    for message in errors[:-1]:
        err_console.print(f"[bold red]error:[/] {escape(message)}", soft_wrap=True)
    if errors:
        fail_result(errors[-1] + tail)
    if strict and warnings:
        fail_result(f"--strict: {len(warnings)} warning(s), the first: {warnings[0]}{tail}")


def fails(errors: list[str], warnings: list[str], strict: bool) -> bool:
    """Whether :func:`settle` would exit 3 (decided before an output is written, so a bad result leaves none)."""
    return bool(errors) or (strict and bool(warnings))

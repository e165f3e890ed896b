"""Entry point of the ``rtkdr`` command: assembles the subcommand modules.

Start-up is paid on every call, so the console script registers only the module of the command it is
asked for (``rtkdr run ...`` imports rtkdr.cli.run and nothing of the other fifteen); ``rtkdr --help``,
an unknown name and ``from rtkdr.cli.main import app`` get every command.
"""

from __future__ import annotations

import importlib
import sys

import typer

from rtkdr.cli.common import escape_all_help

# One module per subcommand; each defines register(app).
COMMANDS: tuple[str, ...] = (
    "rtkdr.cli.run",
    "rtkdr.cli.eval_cmd",
    "rtkdr.cli.params",
    "rtkdr.cli.demo",
    "rtkdr.cli.bench",
    "rtkdr.cli.replay",
    "rtkdr.cli.compare",
    "rtkdr.cli.sweep",
    "rtkdr.cli.simulate",
    "rtkdr.cli.view",
    "rtkdr.cli.report",
    "rtkdr.cli.info",
    "rtkdr.cli.check",
    "rtkdr.cli.convert",
    "rtkdr.cli.export",
    "rtkdr.cli.live",
    "rtkdr.cli.receiver",
    "rtkdr.cli.studio",
)

# Command name -> the module that registers it, for the one-module start (tests/test_startup.py checks
# every entry); a command missing here still works, through the full registration.
COMMAND_MODULES: dict[str, str] = {
    "run": "rtkdr.cli.run",
    "eval": "rtkdr.cli.eval_cmd",
    "params": "rtkdr.cli.params",
    "demo": "rtkdr.cli.demo",
    "bench": "rtkdr.cli.bench",
    "replay": "rtkdr.cli.replay",
    "compare": "rtkdr.cli.compare",
    "sweep": "rtkdr.cli.sweep",
    "simulate": "rtkdr.cli.simulate",
    "view": "rtkdr.cli.view",
    "report": "rtkdr.cli.report",
    "info": "rtkdr.cli.info",
    "check": "rtkdr.cli.check",
    "convert": "rtkdr.cli.convert",
    "export": "rtkdr.cli.export",
    "live": "rtkdr.cli.live",
    "receiver": "rtkdr.cli.receiver",
    "studio": "rtkdr.cli.studio",
}


def _print_version(value: bool) -> None:
    if value:
        from rtkdr import __version__

        typer.echo(f"rtkdr {__version__}")
        raise typer.Exit()


def build_app(modules: tuple[str, ...] | list[str] = COMMANDS) -> typer.Typer:
    """The ``rtkdr`` Typer app with the commands of ``modules`` registered."""
    new = typer.Typer(
        name="rtkdr",
        help="Lane-level vehicle position from low-cost RTK GNSS + CAN wheel/yaw-rate + IMU.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
    )

    @new.callback()
    def _root(
        version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True, help="print the version and exit"),
    ) -> None:
        pass

    for name in modules:
        importlib.import_module(name).register(new)
    escape_all_help(new)  # rich would eat "[deg]", "NAME[@t0:t1]", "[can]" in help texts
    return new


def __getattr__(name: str):
    # ``app`` (every command) is built on first use, so that importing this module stays cheap
    if name == "app":
        full = build_app()
        globals()["app"] = full
        return full
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def app_for(argv: list[str]) -> typer.Typer:
    """The app for one command line: only the named command's module when it is known, else all."""
    first = next((a for a in argv if not a.startswith("-")), None)
    module = COMMAND_MODULES.get(first) if first is not None else None
    if module is None or module not in COMMANDS:
        return __getattr__("app")
    return build_app([module])


def main() -> None:
    """Console-script entry point."""
    app_for(sys.argv[1:])(prog_name="rtkdr")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

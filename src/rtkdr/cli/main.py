"""Entry point of the ``rtkdr`` command: assembles the subcommand modules."""

from __future__ import annotations

import importlib
import sys

import typer

from rtkdr.cli.common import escape_all_help

app = typer.Typer(
    name="rtkdr",
    help="Lane-level vehicle position from low-cost RTK GNSS + CAN wheel/yaw-rate + IMU.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

def _print_version(value: bool) -> None:
    if value:
        from rtkdr import __version__

        typer.echo(f"rtkdr {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True, help="print the version and exit"),
) -> None:
    pass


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
    "rtkdr.cli.convert",
    "rtkdr.cli.export",
    "rtkdr.cli.live",
    "rtkdr.cli.receiver",
    "rtkdr.cli.studio",
)

for _name in COMMANDS:
    importlib.import_module(_name).register(app)
escape_all_help(app)  # rich would eat "[deg]", "NAME[@t0:t1]", "[can]" in help texts


def main() -> None:
    """Console-script entry point."""
    app(prog_name="rtkdr")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

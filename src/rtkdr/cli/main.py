"""Entry point of the ``rtkdr`` command: assembles the subcommand modules."""

from __future__ import annotations

import importlib
import sys

import typer

app = typer.Typer(
    name="rtkdr",
    help="Lane-level vehicle position from low-cost RTK GNSS + CAN wheel/yaw-rate + IMU.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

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
)

for _name in COMMANDS:
    importlib.import_module(_name).register(app)


def main() -> None:
    """Console-script entry point."""
    app(prog_name="rtkdr")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""``rtkdr receiver configure``: set a u-blox receiver up for rtkdr (a thin layer over :mod:`rtkdr.live.ubx_config`)."""

from __future__ import annotations

import typer
from rich.markup import escape

from rtkdr.cli.common import console, err_console


def register(app: typer.Typer) -> None:
    receiver = typer.Typer(help="Receiver set-up (u-blox generation 9+: F9P, F9R, M9N).", no_args_is_help=True)

    @receiver.command("configure")
    def configure(
        port: str = typer.Option(..., "--port", help="the receiver: serial:///dev/ttyACM0 or a device path"),
        rate: float = typer.Option(10.0, "--rate", help="navigation rate in Hz (CFG-RATE-MEAS = 1000/rate ms)"),
        baud: int = typer.Option(115200, "--baud", help="serial baud rate (ignored on USB)"),
        interface: str = typer.Option("usb", "--interface", help="the receiver port the messages go out on: usb | uart1 | uart2 | i2c | spi"),
        ubx: bool = typer.Option(False, "--ubx", help="also UBX NAV-PVT and NAV-HPPOSLLH (mm positions)"),
        esf_meas_off: bool = typer.Option(False, "--esf-meas-off", help="stop UBX-ESF-MEAS (F9R; CAN gives the wheels)"),
        no_high_precision: bool = typer.Option(False, "--no-high-precision", help="leave CFG-NMEA-HIGHPREC off (5 decimals of minutes)"),
        save: bool = typer.Option(False, "--save", help="also write to battery-backed RAM and flash (survives a power cycle), once every setting is acknowledged in RAM"),
        timeout_s: float = typer.Option(2.0, "--timeout-s", help="wait this long for each UBX-ACK"),
    ) -> None:
        """Measurement rate, GGA/RMC/GST on, high-precision NMEA (optional NAV-PVT/HPPOSLLH, ESF-MEAS off); every CFG-VALSET checked for its ACK in RAM before anything is saved; a refusal says what was and was not applied."""
        from rtkdr.live.ubx_config import LAYERS, ReceiverConfigError, plan
        from rtkdr.live.ubx_config import configure as run_configure

        layers = LAYERS["ram"] | ((LAYERS["bbr"] | LAYERS["flash"]) if save else 0)
        try:  # an option to fix is exit 2 (README, exit codes); the receiver refusing or not answering is 1
            groups = plan(rate, interface, ubx=ubx, esf_meas_off=esf_meas_off, high_precision_nmea=not no_high_precision)
        except ReceiverConfigError as exc:
            err_console.print(f"[bold red]error:[/] {escape(str(exc))}", soft_wrap=True)
            raise typer.Exit(2) from None
        try:
            result = run_configure(port, groups, layers=layers, baud=baud, timeout_s=timeout_s)
        except ReceiverConfigError as exc:
            err_console.print(f"[bold red]error:[/] {escape(str(exc))}", soft_wrap=True)
            raise typer.Exit(2 if str(exc).startswith("cannot open") else 1) from None
        for line in result.log:
            console.print(escape(line), highlight=False, soft_wrap=True)
        where = "RAM, then saved to BBR and flash" if save else "RAM (lost at power off; --save keeps it)"
        console.print(f"[green]configured[/] {escape(port)}: {result.items} keys in {len(result.acked)} CFG-VALSET, all acknowledged in {where}")

    app.add_typer(receiver, name="receiver")

"""``rtkdr studio DRIVE [DRIVE...]``: change a parameter in the browser, run, see every track move (docs/studio.md)."""

from __future__ import annotations

from pathlib import Path

import typer

from rtkdr.cli.common import console, err_console, user_errors


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def studio(
        drives: list[Path] = typer.Argument(..., help="drive folder(s); the first is shown first"),
        port: int = typer.Option(8050, "--port", min=1, max=65535, help="TCP port"),
        host: str = typer.Option("127.0.0.1", "--host", help="address to bind (loopback unless --allow-remote)"),
        allow_remote: bool = typer.Option(False, "--allow-remote", help="allow a non-loopback --host (the studio has no authentication)"),
        workers: int = typer.Option(0, "--workers", min=0, help="worker processes for 'run all' (0: one per drive, at most the CPU count)"),
        no_first_run: bool = typer.Option(False, "--no-first-run", help="do not run the first drive with the defaults before serving"),
    ) -> None:
        """A local web app: parameters panel, background runs, four tracks, epoch debugger, video, run all."""
        from rtkdr.studio.server import BindRefused, check_bind

        try:
            check_bind(host, allow_remote)
        except BindRefused as exc:
            err_console.print(f"[bold red]error:[/] {exc}", soft_wrap=True, markup=True, highlight=False)
            raise typer.Exit(2) from None
        try:
            from rtkdr.studio.app import create_app
            from rtkdr.studio.server import allowed_hosts, page_url, serve
            from rtkdr.studio.state import Studio
        except ImportError as exc:
            err_console.print(f"[bold red]error:[/] the studio needs starlette, uvicorn and plotly: pip install 'rtkdr[studio,viewer]' ({exc})")
            raise typer.Exit(2) from None
        st = Studio(list(drives), workers or None)
        if not no_first_run:
            run = st.run_now(st.slots[0], {})
            console.print(f"[dim]{st.slots[0].drive.name}: first run with the defaults in {run.wall_s:.2f} s[/]")
        app = create_app(st, allowed_hosts(host, allow_remote))  # a new random token at every start
        console.print(f"rtkdr studio: {page_url(host, port, app.state.token)}  ({len(st.slots)} drive(s); Ctrl-C stops)",
                      soft_wrap=True, markup=False, highlight=False)
        console.print("[dim]open that URL: the token in it is required by every API call and is new at every start[/]")
        serve(app, host=host, port=port, allow_remote=allow_remote)

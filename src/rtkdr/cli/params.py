"""``rtkdr params``: every estimator parameter with its value, unit and meaning."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table as RichTable

from rtkdr.cli.common import ParamsOption, SetOption, console, load_params, user_errors


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def params(
        params: Path = ParamsOption,
        set_: list[str] = SetOption,
        toml: bool = typer.Option(False, "--toml", help="print as a TOML parameter file instead of a table"),
    ) -> None:
        """Show the parameters (defaults, or a file with --set overrides applied)."""
        from rtkdr.core import Params

        base, overrides = load_params(params, set_)
        p = (base or Params()).with_overrides(overrides)
        if toml:
            typer.echo(params_toml(p))
            return
        table = RichTable(title="rtkdr parameters", title_justify="left")
        for col in ("key", "value", "unit", "meaning"):
            table.add_column(col, overflow="fold")
        for key, value, unit, doc in p.rows():
            table.add_row(key, str(list(value) if isinstance(value, tuple) else value), unit, doc)
        console.print(table)


def params_toml(p) -> str:
    """The parameters as a commented TOML file (loadable with --params)."""
    import tomli_w

    lines = []
    for section, body in p.to_dict().items():
        lines.append(tomli_w.dumps({section: body}).rstrip())
        lines.append("")
    return "\n".join(lines)

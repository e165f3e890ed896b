"""``rtkdr params``: every estimator parameter with its value, unit, valid range and meaning, grouped by section."""

from __future__ import annotations

from pathlib import Path

import typer

from rtkdr.cli.common import ParamsOption, SetOption, load_params, user_errors


def params_text(p) -> str:
    """One line per key, grouped under ``[section]`` headers: ``key = value [unit] in RANGE  # meaning``.

    Plain text, never wrapped by the program (a narrow terminal soft-wraps a
    line; nothing breaks a key in the middle), and valid TOML apart from the
    range and unit notes, which sit in the comment.
    """
    from rtkdr.core.config import SECTIONS, _toml_value
    from rtkdr.core.ranges import RANGES

    lines: list[str] = []
    current = None
    for key, value, unit, doc in p.rows():
        section, _, name = key.partition(".")
        if section != current:
            current = section
            cls_doc = (SECTIONS[section].__doc__ or "").strip().splitlines()
            title = cls_doc[0] if cls_doc and not cls_doc[0].startswith(SECTIONS[section].__name__ + "(") else ""
            lines.append(("" if not lines else "\n") + f"[{section}]" + (f"  # {title}" if title else ""))
        note = f"[{unit}] " if unit else ""
        rng = RANGES.get(key)
        note += f"in {rng}" if rng else "(no range)"
        lines.append(f"{name} = {_toml_value(value)}  # {note}; {doc}")
    return "\n".join(lines)


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def params(
        params: Path = ParamsOption,
        set_: list[str] = SetOption,
        toml: bool = typer.Option(False, "--toml", help="print as a plain TOML parameter file (loadable with --params)"),
    ) -> None:
        """Show the parameters (defaults, or a file with --set overrides applied): section by section, one line per key."""
        from rtkdr.core import Params

        base, overrides = load_params(params, set_)
        p = (base or Params()).with_overrides(overrides)
        typer.echo(params_toml(p) if toml else params_text(p))


def params_toml(p) -> str:
    """The parameters as a TOML file (loadable with --params)."""
    import tomli_w

    lines = []
    for section, body in p.to_dict().items():
        lines.append(tomli_w.dumps({section: body}).rstrip())
        lines.append("")
    return "\n".join(lines)

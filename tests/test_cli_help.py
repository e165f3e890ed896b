"""Issue 14: every option's help renders what the source says (rich markup eats "[deg]" otherwise); rtkdr --version."""

from __future__ import annotations

import inspect
import re
import tomllib
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from rtkdr.cli.main import app

ROOT = Path(__file__).resolve().parents[1]


def _commands():
    return [(c.name or c.callback.__name__.replace("_", "-"), c) for c in app.registered_commands]


def _flat(text: str) -> str:
    text = re.sub(r"[│╭╮╰╯─]", " ", text)
    return re.sub(r"\s+", " ", text)


def _source_help(info) -> str:
    return info.help.replace("\\[", "[")


@pytest.mark.parametrize("name, cmd", _commands(), ids=[n for n, _ in _commands()])
def test_every_option_help_renders_as_written(name, cmd, monkeypatch):
    from typer import rich_utils

    monkeypatch.setattr(rich_utils, "MAX_WIDTH", None)
    r = CliRunner().invoke(app, [name, "--help"], env={"COLUMNS": "3000", "TERMINAL_WIDTH": "3000"})
    assert r.exit_code == 0, r.output
    out = _flat(r.output)
    checked = 0
    for param in inspect.signature(cmd.callback).parameters.values():
        info = param.default
        if isinstance(info, (typer.models.OptionInfo, typer.models.ArgumentInfo)) and info.help:
            want = _flat(_source_help(info))
            assert want in out, f"rtkdr {name} --help: {param.name!r} should read {want!r}"
            checked += 1
    first_line = inspect.getdoc(cmd.callback).splitlines()[0]
    assert _flat(first_line.replace("\\[", "[")) in out
    assert checked or name in ("demo",), name


def test_the_bracketed_texts_of_the_issue():
    r = CliRunner().invoke(app, ["run", "--help"], env={"COLUMNS": "3000"})
    assert "NAME[@t0:t1][,key=value]" in _flat(r.output)
    r = CliRunner().invoke(app, ["live", "--help"], env={"COLUMNS": "3000"})
    out = _flat(r.output)
    assert "overrides the [can] dbc" in out
    r = CliRunner().invoke(app, ["view", "--help"], env={"COLUMNS": "3000"})
    assert "LAT,LON [deg]" in _flat(r.output)


def test_version_matches_the_package_metadata():
    from importlib.metadata import version

    r = CliRunner().invoke(app, ["--version"])
    assert r.exit_code == 0
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert r.output.strip() == f"rtkdr {pyproject}" == f"rtkdr {version('rtkdr')}"


def test_pyproject_license_is_spdx_and_all_has_rosbags():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT"  # an SPDX expression; the {text = ...} table is deprecated by setuptools
    extras = project["optional-dependencies"]
    assert "rosbag" in extras["all"][0] and any(d.startswith("rosbags") for d in extras["rosbag"])

"""Start-up (issue 13.3): the CLI imports the heavy packages only where they are used.

Behaviour, not timing: which modules a fresh interpreter has loaded after importing the entry point
(or building the one-command app of ``rtkdr run``), checked in a subprocess; plus the table that
lets the console script register a single command.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import typer

HEAVY = ("matplotlib", "plotly", "dask", "distributed", "pyproj", "pyarrow", "scipy", "pandas", "shapely", "cantools", "can")


def _loaded_after(code: str) -> set[str]:
    probe = code + f"\nimport json, sys\nprint(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_importing_the_entry_point_loads_no_heavy_package():
    assert _loaded_after("import rtkdr.cli.main") == set()


def test_the_run_command_starts_without_plotting_dask_or_projection_packages():
    loaded = _loaded_after("from rtkdr.cli.main import app_for\napp_for(['run', '--help'])")
    assert loaded == set()
    # and the whole CLI (rtkdr --help) at least never loads plotting or Dask
    loaded = _loaded_after("from rtkdr.cli.main import app\nassert app.registered_commands")
    assert not loaded & {"matplotlib", "plotly", "dask", "distributed", "scipy", "pandas"}, loaded


def test_command_table_names_the_module_that_registers_each_command():
    from rtkdr.cli.main import COMMAND_MODULES, COMMANDS, build_app

    assert set(COMMAND_MODULES.values()) <= set(COMMANDS)
    for command, module in COMMAND_MODULES.items():
        app = build_app([module])
        names = {c.name or c.callback.__name__ for c in app.registered_commands} | {g.name for g in app.registered_groups}
        assert command in names, (command, module, names)


@pytest.mark.parametrize("argv, expected", [(["run", "x"], 1), (["--help"], None), (["no-such-command"], None), ([], None)])
def test_app_for_registers_one_module_for_a_known_command(argv, expected):
    from rtkdr.cli.main import COMMANDS, app_for

    app = app_for(argv)
    n = len(app.registered_commands) + len(app.registered_groups)
    if expected is None:
        assert n >= len(COMMANDS)
    else:
        assert n == expected


def test_simulate_defaults_spelled_in_the_cli_are_the_simulators():
    from rtkdr.cli import simulate
    from rtkdr.sim import profiles

    assert simulate.DEFAULT_GNSS_PROFILE == profiles.DEFAULT_GNSS_PROFILE
    assert simulate.DEFAULT_VEHICLE_PROFILE == profiles.DEFAULT_VEHICLE_PROFILE


def test_user_errors_still_become_one_red_line(tmp_path):
    from typer.testing import CliRunner

    from rtkdr.cli.main import app_for

    runner = CliRunner()
    result = runner.invoke(app_for(["run"]), ["run", str(tmp_path / "missing"), "-o", str(tmp_path / "t.csv")])
    assert result.exit_code == 2, result.output
    assert "not a drive folder" in result.output and "Traceback" not in result.output
    assert isinstance(app_for(["run"]), typer.Typer)

"""Issue 14: every parameter has a documented valid range, checked when Params is built; rtkdr params one line per key."""

from __future__ import annotations

import tomllib

import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.core.config import SECTIONS, ConfigError, Params
from rtkdr.core.ranges import RANGES, parse_interval, range_error


def test_every_parameter_has_a_range_and_its_default_is_inside():
    keys = [k for k, *_ in Params().rows()]
    missing = [k for k in keys if k not in RANGES]
    assert not missing, f"give these parameters a range in src/rtkdr/core/ranges.py: {missing}"
    assert not set(RANGES) - set(keys), "ranges for parameters that no longer exist"
    for key, value, *_ in Params().rows():
        assert range_error(key, value) is None, key


@pytest.mark.parametrize(
    "override, message",
    [
        ("validation.max_error_m=-1", "validation.max_error_m = -1.0 is outside its valid range (0, 10000]"),
        ("fusion.method=kalman", "fusion.method = 'kalman' is not one of ekf | paper"),
        ("gnss.position_fixes=[1, 9]", "[9] not in [0, 8]"),
        ("scale.max_error_frac=0.9", "outside its valid range (0, 0.5]"),
        ("gnss.latency_s=-2", "outside its valid range [-1, 1]"),
    ],
)
def test_out_of_range_overrides_are_refused(override, message):
    r = CliRunner().invoke(app, ["params", "--set", override])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert message in r.output.replace("\n", "")


def test_in_range_values_pass_and_bounds_are_as_written():
    assert Params().with_overrides({"gnss.latency_s": -1.0, "validation.max_error_m": 10000}).gnss.latency_s == -1.0
    iv = parse_interval("(0, 5]")
    assert not iv.contains(0.0) and iv.contains(5.0) and iv.contains(1e-9) and not iv.contains(5.0001)
    with pytest.raises(ConfigError, match="max_error_m"):
        Params().with_overrides({"validation.max_error_m": 0.0})


def test_a_params_file_out_of_range_names_the_file(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[validation]\nmax_error_m = -0.5\n")
    with pytest.raises(ConfigError, match=r"p\.toml: validation\.max_error_m = -0\.5 is outside"):
        Params.from_toml(f)


def test_params_one_line_per_key_grouped_by_section_and_loadable():
    r = CliRunner().invoke(app, ["params"], env={"COLUMNS": "40"})
    assert r.exit_code == 0
    lines = r.output.splitlines()
    rows = Params().rows()
    headers = [ln for ln in lines if ln.startswith("[")]
    assert [h.split("]")[0][1:] for h in headers] == list(SECTIONS)
    keyed = [ln for ln in lines if " = " in ln and not ln.startswith("[")]
    assert len(keyed) == len(rows)  # one line per key, whatever the width
    for (key, value, unit, doc), line in zip(rows, keyed):
        name = key.split(".", 1)[1]
        assert line.startswith(f"{name} = ") and RANGES.get(key, "(no range)") in line and doc in line
    # the listing itself is a TOML parameter file
    assert Params.from_dict(tomllib.loads(r.output)) == Params()

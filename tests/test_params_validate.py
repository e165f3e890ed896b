"""Params validated at construction (issue 12.5): every choice, range, type and order from core/ranges.py, however Params is built."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from rtkdr.core.config import ConfigError, GnssConfig, Params, ValidationConfig, VehicleConfig
from rtkdr.core.ranges import FREE_TEXT, ORDER, RANGES, parse_interval

DRIVE = Path(__file__).parent / "data" / "rtklib-drive-0708"
RTKDR = [sys.executable, "-m", "rtkdr.cli.main"]

BAD = [
    ("vehicle.speed_source", "foo", "vehicle.speed_source = 'foo' is not one of rear | front | all"),
    ("validation.fit_points", 4, "validation.fit_points = 4 is not odd (valid: odd in [3, 99]"),
    ("validation.fit_points", 1, "validation.fit_points = 1 is outside its valid range [3, 99]"),
    ("slope.tau_s", 0.0, "slope.tau_s = 0.0 is outside its valid range (0, 3600]"),
    ("fusion.heading_time_const_s", 0.0, "fusion.heading_time_const_s = 0.0 is outside its valid range (0, 3600]"),
    ("gnss.std_float_m", -0.3, "gnss.std_float_m = -0.3 is outside its valid range (0, 10000]"),
    ("fusion.method", "kalman", "fusion.method = 'kalman' is not one of ekf | paper"),
    ("drift.step_min_dps", 0.2, "drift.step_min_dps = 0.2 is above drift.step_init_dps = 0.05"),
    ("validation.max_fit_points", 3, "validation.fit_points = 5 is above validation.max_fit_points = 3"),
    ("fusion.heading_min_ratio", 0.9, "fusion.heading_min_ratio = 0.9 is above fusion.heading_max_ratio = 0.5"),
]


@pytest.mark.parametrize("key, value, message", BAD)
def test_bad_values_are_refused_by_override_file_and_python(tmp_path, key, value, message):
    with pytest.raises(ConfigError) as exc:
        Params().with_overrides({key: value})
    assert str(exc.value).startswith("--set: ") and message in str(exc.value)
    section, name = key.split(".")
    f = tmp_path / "p.toml"
    f.write_text(f"[{section}]\n{name} = {value!r}\n".replace("'", '"'))
    with pytest.raises(ConfigError, match=r"p\.toml: ") as exc:
        Params.from_toml(f)
    assert message in str(exc.value)
    # in Python: a section alone checks its own fields, Params checks the order of pairs
    with pytest.raises(ConfigError) as exc:
        Params(**{section: dataclasses.replace(getattr(Params(), section), **{name: value})})
    assert message in str(exc.value)


def test_types_are_checked_in_python():
    with pytest.raises(ConfigError, match=r"validation\.fit_points must be int like 5, got 5\.0"):
        ValidationConfig(fit_points=5.0)
    with pytest.raises(ConfigError, match=r"gnss\.position_fixes must be tuple\[int, \.\.\.\] like \[1, 2, 4, 5\], got \[1, 2\]"):
        GnssConfig(position_fixes=[1, 2])
    with pytest.raises(ConfigError, match=r"vehicle\.speed_source must be str"):
        VehicleConfig(speed_source=1)
    with pytest.raises(ConfigError, match=r"\[vehicle\] must be a VehicleConfig, got str"):
        Params(vehicle="rear")
    assert VehicleConfig(max_gap_s=1).max_gap_s == 1  # an int where a float is wanted is a number all the same


def test_pairs_may_be_changed_together_in_any_order():
    p = Params().with_overrides({"drift.step_max_dps": 0.5, "drift.step_init_dps": 0.3, "drift.step_min_dps": 0.2})
    assert (p.drift.step_min_dps, p.drift.step_init_dps, p.drift.step_max_dps) == (0.2, 0.3, 0.5)
    assert Params().with_overrides({"validation.fit_points": 7, "validation.max_fit_points": 7}).validation.fit_points == 7
    assert p.validate() is p


def test_the_tables_are_complete_and_the_defaults_valid():
    keys = {k for k, *_ in Params().rows()}
    assert {k for pair in ORDER for k in pair} <= keys
    assert set(RANGES) == keys
    values = {k: v for k, v, *_ in Params().rows()}
    assert all(values[a] <= values[b] for a, b in ORDER)


def _outside(text: str) -> list:
    """Values just outside a range text (the bound itself when it is excluded)."""
    if text in (FREE_TEXT, "true | false"):
        return []
    if text.startswith("fix codes in"):
        return [(1, 9), (-1,)]
    odd = text.startswith("odd in ")
    iv = parse_interval(text.removeprefix("odd in "))
    if iv is None:
        return ["not-a-choice"]
    out = [iv.lo if not iv.lo_closed else iv.lo - (2 if odd else 1)]
    if iv.hi != float("inf"):
        out.append(iv.hi if not iv.hi_closed else iv.hi + (2 if odd else 1))
    return out


@pytest.mark.parametrize("key", sorted(RANGES))
def test_every_key_refuses_values_outside_its_range(key):
    section, name = key.split(".")
    current = getattr(getattr(Params(), section), name)
    for bad in _outside(RANGES[key]):
        value = int(bad) if isinstance(current, int) and not isinstance(current, bool) and isinstance(bad, float) else bad
        with pytest.raises(ConfigError, match=rf"{key} = "):
            Params().with_overrides({key: value})
    if isinstance(current, bool):
        with pytest.raises(ConfigError, match=key):
            Params(**{section: dataclasses.replace(getattr(Params(), section), **{name: 1})})


def test_run_with_an_unknown_speed_source_is_one_line_and_exit_2():
    r = subprocess.run(RTKDR + ["run", str(DRIVE), "--set", "vehicle.speed_source=foo", "-o", "/dev/null"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr + r.stdout
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert lines == ["error: --set: vehicle.speed_source = 'foo' is not one of rear | front | all (rtkdr params lists every range)"]

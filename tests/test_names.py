"""Issue 26, "names that are true": the fused track and the baseline are named for the fixes the drive has.

Before: ``rtkdr eval`` and ``rtkdr report`` headed the fused column "RTK+DR" on
every drive, the single-point comma2k19 drive and a simulated single-point
receiver included. Now one function (``rtkdr.eval.labels``) names both from the
drive's fix types, and every table, plot, page and JSON takes its names from it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.core.types import Fix
from rtkdr.eval import baseline_label, baseline_name, fused_label, fused_name
from rtkdr.io.drive import load_drive

DATA = Path(__file__).parent / "data"
runner = CliRunner()
SHORT = {"route.parked_s": 5.0}  # the parking preset in 3.6 min instead of 6


def test_labels_known_answers():
    assert fused_label([1] * 10) == "GNSS+DR" and baseline_label([1] * 10) == "GNSS only (single point)"
    assert fused_label([2, 2, 1]) == "GNSS+DR" and baseline_label([2, 2, 1]) == "GNSS only (single point + DGNSS)"
    assert fused_label([4] * 9 + [5]) == "RTK+DR" and baseline_label([4] * 9 + [5]) == "GNSS only (RTK fixed + RTK float)"
    assert fused_label([5] * 3) == "RTK+DR" and baseline_label([5] * 3) == "GNSS only (RTK float)"
    # a real RTK drive with a few single fixes (start-up, a bridge) is still RTK; one mostly single point is not
    assert fused_label([4] * 8 + [1] * 2) == "RTK+DR"
    assert fused_label([4] * 4 + [1] * 6) == "GNSS+DR"
    assert baseline_label([4] * 4 + [1] * 6) == "GNSS only (single point + RTK fixed)"
    # fix 0 has no position: it names nothing; no fix at all is plain "GNSS only"
    assert fused_label([0] * 50 + [4]) == "RTK+DR" and baseline_label([0, 0, 1]) == "GNSS only (single point)"
    assert fused_label([]) == "GNSS+DR" and baseline_label([0, 0]) == "GNSS only"
    assert baseline_label([Fix.DEAD_RECKONING, Fix.SINGLE]) == "GNSS only (single point + receiver DR)"


def test_bundled_drives_named_after_their_fixes(comma_drive):
    # comma2k19: a u-blox M8, every fix single point
    assert (fused_name(comma_drive), baseline_name(comma_drive)) == ("GNSS+DR", "GNSS only (single point)")
    # the RTKLIB drive: 2189 RTK fixed, 8 float
    rtk = load_drive(DATA / "rtklib-drive-0708")
    assert (fused_name(rtk), baseline_name(rtk)) == ("RTK+DR", "GNSS only (RTK fixed + RTK float)")


@pytest.fixture(scope="module")
def single_point_drive(tmp_path_factory) -> Path:
    from rtkdr import sim

    folder = tmp_path_factory.mktemp("names") / "single"
    sim.write_drive(sim.simulate("parking", seed=3, overrides=SHORT, gnss_profile="single-5hz"), folder)
    return folder


def test_results_table_on_a_single_point_drive(single_point_drive, tmp_path):
    """The issue's row: a single-point drive's table was headed "RTK+DR" beside the baseline."""
    track, js = tmp_path / "track.csv", tmp_path / "m.json"
    assert runner.invoke(app, ["run", str(single_point_drive), "-o", str(track)]).exit_code == 0
    res = runner.invoke(app, ["eval", str(track), str(single_point_drive), "--json", str(js), "--plot", str(tmp_path / "lat.png")],
                        terminal_width=200)
    assert res.exit_code == 0, res.output
    head = next(line for line in res.output.splitlines() if "metric" in line)
    assert "GNSS only (single point)" in head and "GNSS+DR" in head, head
    assert "RTK" not in res.output  # nowhere: not in the header, not in the caption
    assert "GNSS+DR = the fused track" in res.output
    m = json.loads(js.read_text())
    assert (m["fused_name"], m["baseline_name"]) == ("GNSS+DR", "GNSS only (single point)")
    assert m["fused"]["name"] == "GNSS+DR"
    # the HTML report of the same track: its metrics and segment tables, its viewer
    page = tmp_path / "report.html"
    res = runner.invoke(app, ["report", str(single_point_drive), str(track), "-o", str(page)])
    assert res.exit_code == 0, res.output
    html = page.read_text()
    assert "<th>GNSS+DR</th>" in html and "<th>GNSS only (single point)</th>" in html
    assert "RTK+DR" not in html and "RTK only" not in html


def test_an_rtk_drive_keeps_the_rtk_class(tmp_path):
    """The same drive with the default RTK receiver: the fused column is RTK+DR, the baseline lists its classes."""
    from rtkdr import sim

    folder = tmp_path / "rtk"
    sim.write_drive(sim.simulate("parking", seed=3, overrides=SHORT), folder)
    d = load_drive(folder)
    counts = {f: sum(g.fix == f for g in d.gnss) for f in (Fix.SINGLE, Fix.RTK_FIXED, Fix.RTK_FLOAT)}
    assert counts[Fix.RTK_FIXED] > counts[Fix.SINGLE]  # what makes it an RTK drive
    track = tmp_path / "track.csv"
    assert runner.invoke(app, ["run", str(folder), "-o", str(track)]).exit_code == 0
    res = runner.invoke(app, ["eval", str(track), str(folder)], terminal_width=200)
    assert res.exit_code == 0, res.output
    head = next(line for line in res.output.splitlines() if "metric" in line)
    assert "RTK+DR" in head and "GNSS+DR" not in head, head
    assert baseline_name(d) in head and "RTK fixed" in baseline_name(d)


def test_params_print_the_noise_densities_true_units():
    """A random walk is per sqrt(s), a white-noise density per sqrt(Hz), a variance per metre m^2/m (they were shown as
    [deg/s], [1], [s], [m]: the unit of the name's suffix)."""
    res = runner.invoke(app, ["params"])
    assert res.exit_code == 0, res.output
    unit = {}
    for line in res.output.splitlines():
        if " = " in line and "# [" in line:
            name = line.split(" = ")[0]
            unit[name] = line.split("# [", 1)[1].split("]", 1)[0]
    assert unit["yaw_noise_dps"] == "deg/s/sqrt(Hz)"
    assert unit["offset_walk_dps"] == "deg/s/sqrt(s)"
    assert unit["scale_walk_frac"] == "1/sqrt(s)"
    assert unit["latency_walk_s"] == "s/sqrt(s)"
    assert unit["pos_noise_m2_per_m"] == "m^2/m"
    assert unit["error_per_m"] == "m/m" and unit["bridge_rate_hz"] == "Hz"
    # every parameter that is a random walk or a density says so in its unit
    from rtkdr.core import Params

    for key, _, u, doc in Params().rows():
        if "random walk" in doc or "density" in doc:
            assert "sqrt" in u or "/m" in u, (key, u, doc)
    # the values are what they were: only the unit column changed
    p = Params()
    assert (p.ekf.yaw_noise_dps, p.ekf.offset_walk_dps, p.ekf.scale_walk_frac, p.ekf.latency_walk_s, p.ekf.pos_noise_m2_per_m) == \
        (0.05, 0.001, 0.00002, 0.0002, 0.0004)

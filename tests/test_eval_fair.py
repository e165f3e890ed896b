"""Issue 14: the baseline is named after its fixes, scored on the same epochs, steps are not gaps, faults reach the baseline."""

from __future__ import annotations

import dataclasses

import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.core.types import Fix
from rtkdr.eval import baseline_name, evaluate_drive
from rtkdr.eval.report import header, metric_rows
from rtkdr.faults import mid_gnss_outage
from rtkdr.io.track import read_track_csv, write_track_csv
from rtkdr.replay import run_drive


@pytest.fixture(scope="module")
def outage(comma_drive):
    d = mid_gnss_outage(comma_drive, 30.0)
    result = run_drive(d)
    return d, result, evaluate_drive(result.track, d)


def test_baseline_named_after_its_fixes(comma_drive):
    assert baseline_name(comma_drive) == "GNSS only (single point)"
    rtk = comma_drive.replace_streams(gnss=[g._replace(fix=Fix.RTK_FIXED) if i % 2 else g for i, g in enumerate(comma_drive.gnss)])
    assert baseline_name(rtk) == "GNSS only (single point + RTK fixed)"
    dgnss = comma_drive.replace_streams(gnss=[g._replace(fix=Fix.DGNSS) for g in comma_drive.gnss])
    assert baseline_name(dgnss) == "GNSS only (DGNSS)"


def test_both_scored_on_the_same_epochs(outage):
    d, result, ev = outage
    # the baseline has no position for the 30 s outage (~half the drive): the fair table uses only the common epochs
    assert ev.rtk_only.coverage < 0.55 and ev.fused.coverage > 0.98
    assert ev.fused_common.lateral.n == ev.baseline_common.lateral.n == ev.n_common
    assert ev.n_common <= ev.rtk_only.lateral.n
    assert ev.fused_common.lateral.n < ev.fused.lateral.n  # the outage epochs are not in the common statistics
    rows = {r[0]: r for r in metric_rows(ev)}
    no_pos = rows["no position [% of epochs]"]
    assert float(no_pos[1]) == pytest.approx(100 * (1 - ev.rtk_only.coverage), abs=0.06)
    assert float(rows["lateral mean [m]"][2]) == pytest.approx(ev.fused_common.lateral.mean_m, abs=5e-4)
    assert header(ev) == ("metric", "GNSS only (single point)", "GNSS+DR")


def test_outage_row_says_what_gnss_only_does(outage):
    d, result, ev = outage
    drift_rows = [r for r in metric_rows(ev) if r[0].startswith("[outage")]
    assert len(drift_rows) == 2  # the segment row and the drift row
    length = ev.fused.drift[0].length_m
    assert 450 < length < 600
    for _, base, fused in drift_rows:
        assert base == f"no position for {length:.0f} m"
        assert fused[0].isdigit()


def test_steps_are_only_within_the_gap_limit_and_gaps_are_reported(outage):
    d, result, ev = outage
    # before: "largest step 514 m" for the baseline was the outage itself
    assert ev.rtk_only.max_step_m < 10.0
    g = ev.rtk_only.gaps
    assert g.n_gaps == 1 and 29.0 < g.max_gap_s < 31.5 and 450 < g.max_gap_driven_m < 600
    assert ev.fused.gaps.n_gaps == 0
    row = next(r for r in metric_rows(ev) if r[0].startswith("gaps"))
    assert row[1].startswith("1 / 30.") and row[2] == "none"


def test_eval_after_run_fault_scores_a_faulted_baseline(comma_drive_path, tmp_path):
    track = tmp_path / "f.csv"
    r = CliRunner().invoke(app, ["run", str(comma_drive_path), "-o", str(track), "--fault", "gnss-off@15:45"])
    assert r.exit_code == 0, r.output
    assert read_track_csv(track).injected_faults == ("gnss-off@15:45",)
    r = CliRunner().invoke(app, ["eval", str(track), str(comma_drive_path), "--json", str(tmp_path / "m.json")])
    assert r.exit_code == 0, r.output
    assert "same faults" in r.output and "gnss-off@15:45" in r.output
    import json

    data = json.loads((tmp_path / "m.json").read_text())
    assert data["baseline_faults"] == ["gnss-off@15:45"]
    assert data["rtk_only"]["coverage"] < 0.55  # the baseline lost the same 30 s
    r = CliRunner().invoke(app, ["eval", str(track), str(comma_drive_path), "--unfaulted-baseline", "--json", str(tmp_path / "u.json")])
    assert r.exit_code == 0 and "unfaulted" in r.output
    assert json.loads((tmp_path / "u.json").read_text())["rtk_only"]["coverage"] > 0.98


def test_eval_of_a_track_from_another_time_is_exit_3(comma_drive, comma_drive_path, tmp_path):
    """Issue 26.2: a track from another time is said, and it is not a result (exit 3, no table)."""
    result = run_drive(comma_drive)
    shifted = dataclasses.replace(result.track, t_s=result.track.t_s - 86400.0)
    write_track_csv(shifted, tmp_path / "other.csv")
    ev = evaluate_drive(shifted, comma_drive)
    assert ev.fused.coverage == 0 and any("do not overlap in time" in n for n in ev.notes)
    r = CliRunner().invoke(app, ["eval", str(tmp_path / "other.csv"), str(comma_drive_path)])
    assert r.exit_code == 3 and "do not overlap in time" in r.output and "lateral mean" not in r.output


def test_eval_outputs_into_missing_folders_and_directories(comma_drive_path, tmp_path):
    r = CliRunner().invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path / "t.csv")])
    assert r.exit_code == 0
    r = CliRunner().invoke(app, ["eval", str(tmp_path / "t.csv"), str(comma_drive_path), "--plot", str(tmp_path / "no" / "such" / "lat.png"),
                                 "--json", str(tmp_path / "deeper" / "m.json")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "no" / "such" / "lat.png").stat().st_size > 1000 and (tmp_path / "deeper" / "m.json").is_file()
    r = CliRunner().invoke(app, ["eval", str(tmp_path / "t.csv"), str(comma_drive_path), "--plot", str(tmp_path)])
    assert r.exit_code == 2 and "is a directory" in r.output and "lateral mean" not in r.output


def test_run_into_a_directory_is_one_clear_line(comma_drive_path, tmp_path):
    r = CliRunner().invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path)])
    assert r.exit_code == 2 and "is a directory" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path / "a" / "b" / "t.csv")])
    assert r.exit_code == 0 and (tmp_path / "a" / "b" / "t.csv").is_file()


def test_two_outages_of_one_kind_get_rows_that_can_be_told_apart(outage):
    """deep-urban has two 40 s outages (two rows '[outage 320 m]' with different values and no way to tell which)."""
    d, result, ev = outage
    one = ev.fused.drift[0]
    twice = dataclasses.replace(ev, fused=dataclasses.replace(ev.fused, drift=[one, dataclasses.replace(one, t_start_s=one.t_start_s + 100.0)]))
    names = [r[0] for r in metric_rows(twice) if "drift [%]" in r[0]]
    assert names == [f"[outage 1 of 2, {one.length_m:.0f} m] max error [m] / drift [%]",
                     f"[outage 2 of 2, {one.length_m:.0f} m] max error [m] / drift [%]"]
    assert [r[0] for r in metric_rows(ev) if "drift [%]" in r[0]] == [f"[outage {one.length_m:.0f} m] max error [m] / drift [%]"]

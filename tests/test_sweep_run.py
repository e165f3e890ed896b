"""Sweeps that run: engines give identical tables, resume, failures, random draws, best.toml, CLI."""

from __future__ import annotations

import math
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from typer.testing import CliRunner

pytest.importorskip("pyarrow")
pytest.importorskip("distributed")

import pyarrow.parquet as pq  # noqa: E402

from rtkdr.cli.main import app  # noqa: E402
from rtkdr.core import Params  # noqa: E402
from rtkdr.data import COMMA2K19_DRIVE  # noqa: E402
from rtkdr.sweep import EngineSpec, SweepInterrupted, execute_sweep, finish_sweep, plan_sweep, read_journal, run_sweep  # noqa: E402
from rtkdr.sweep.runner import JOURNAL_NAME  # noqa: E402

GRIDS = ["validation.max_error_m=[0.1,0.5]", "fusion.blend_time_s=[0.5,2.0]"]


@pytest.fixture(scope="module")
def drives(tmp_path_factory) -> list[Path]:
    copy = tmp_path_factory.mktemp("drives") / "rav4-copy"
    shutil.copytree(COMMA2K19_DRIVE, copy)
    return [COMMA2K19_DRIVE, copy]


@pytest.fixture(scope="module")
def plan(drives):
    return plan_sweep(drives, GRIDS, objective="lat_rms_m")


@pytest.fixture(scope="module")
def reference_run(plan, tmp_path_factory):
    """The 2x2 grid over the two drives on local processes: what every other way of running must reproduce."""
    out = tmp_path_factory.mktemp("sweep-processes")
    report = execute_sweep(plan, EngineSpec("processes", workers=2), out)
    return out, report


def rows(out: Path, drop=("wall_s",)) -> list[dict]:
    """The parquet table without wall time; nan made comparable."""
    table = pq.read_table(out / "results.parquet")
    table = table.drop_columns([c for c in drop if c in table.column_names])
    return [{k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()} for r in table.to_pylist()]


def test_reference_run_table_has_the_promised_columns(reference_run, plan):
    out, report = reference_run
    table = pq.read_table(out / "results.parquet")
    assert table.num_rows == 8 == len(plan.jobs)
    cols = table.column_names
    for c in ("job_id", "validation.max_error_m", "fusion.blend_time_s", "drive", "status", "error", "wall_s",
              "lat_rms_m", "lat_mean_m", "lat_max_m", "lat_p95_m", "hz_rms_m", "coverage", "within_3sigma",
              "max_step_m", "max_step_excess_m", "seg_highway_lat_mean_m", "rtk_lat_rms_m", "rtk_coverage"):
        assert c in cols, c
    ids = table.column("job_id").to_pylist()
    assert ids == sorted(ids) and len(set(ids)) == 8
    assert set(table.column("status").to_pylist()) == {"ok"}
    assert set(table.column("drive").to_pylist()) == {COMMA2K19_DRIVE.name, "rav4-copy"}
    csv_lines = (out / "results.csv").read_text().splitlines()
    assert len(csv_lines) == 9 and csv_lines[0].startswith('"job_id","combo_id","validation.max_error_m"')
    # the same drive data under two paths gives the same numbers
    by_combo: dict[str, set] = {}
    for r in table.to_pylist():
        by_combo.setdefault(r["combo_id"], set()).add(r["lat_rms_m"])
    assert all(len(v) == 1 for v in by_combo.values()) and len(by_combo) == 4


def test_best_toml_loads_and_holds_the_best_values(reference_run):
    out, report = reference_run
    table = pq.read_table(out / "results.parquet").to_pylist()
    means: dict[tuple, list[float]] = {}
    for r in table:
        means.setdefault((r["validation.max_error_m"], r["fusion.blend_time_s"]), []).append(r["lat_rms_m"])
    mean = {k: sum(v) / len(v) for k, v in means.items()}
    best = Params.from_toml(out / "best.toml")
    best_key = (best.validation.max_error_m, best.fusion.blend_time_s)
    assert mean[best_key] == min(mean.values())  # the best (several can tie: a key that changes nothing on a drive)
    assert report.best is not None and dict(report.best.combination) == {"validation.max_error_m": best_key[0], "fusion.blend_time_s": best_key[1]}
    # everything not swept is the default
    assert best.with_overrides({"validation.max_error_m": Params().validation.max_error_m, "fusion.blend_time_s": Params().fusion.blend_time_s}) == Params()


def test_dask_local_cluster_gives_the_identical_table(plan, reference_run, tmp_path):
    out, _ = reference_run
    execute_sweep(plan, EngineSpec("dask-local", workers=2), tmp_path)
    assert rows(tmp_path) == rows(out)
    assert (tmp_path / "best.toml").read_text() == (out / "best.toml").read_text()


def test_interrupted_sweep_resumes_and_ends_with_the_same_table(plan, reference_run, tmp_path):
    out, _ = reference_run
    seen = []

    def stop_after_three(result):
        seen.append(result.job_id)
        if len(seen) == 3:
            raise KeyboardInterrupt  # what Ctrl-C does in the middle of a sweep

    with ThreadPoolExecutor(max_workers=1) as ex, pytest.raises(SweepInterrupted) as info:
        run_sweep(list(plan.jobs), ex, tmp_path, on_result=stop_after_three)
    assert info.value.n_done == 3
    journal = read_journal(tmp_path / JOURNAL_NAME)
    assert sorted(journal.results) == sorted(seen)

    starts = []
    with ThreadPoolExecutor(max_workers=2) as ex:
        outcome = run_sweep(list(plan.jobs), ex, tmp_path, on_start=lambda n, skipped: starts.append((n, skipped)))
    assert starts == [(5, 3)]
    assert (outcome.n_skipped, outcome.n_run, outcome.n_failed) == (3, 5, 0)
    finish_sweep(plan, outcome, tmp_path)
    assert rows(tmp_path) == rows(out)
    assert len((tmp_path / JOURNAL_NAME).read_text().splitlines()) == 8


def test_a_line_cut_short_by_a_kill_is_reported_and_its_job_rerun(plan, reference_run, tmp_path):
    out, _ = reference_run
    lines = (out / JOURNAL_NAME).read_text().splitlines()
    (tmp_path / JOURNAL_NAME).write_text("\n".join(lines[:2]) + "\n" + lines[2][:40])  # no newline: killed mid-write
    with ThreadPoolExecutor(max_workers=2) as ex:
        outcome = run_sweep(list(plan.jobs), ex, tmp_path)
    assert outcome.n_skipped == 2 and outcome.n_run == 6 and outcome.bad_journal_lines == (3,)
    after = read_journal(tmp_path / JOURNAL_NAME)
    assert len(after.results) == 8 and after.bad_lines == (3,)  # the appended lines are intact
    finish_sweep(plan, outcome, tmp_path)
    assert rows(tmp_path) == rows(out)


def test_failing_jobs_are_recorded_and_the_others_finish(tmp_path):
    missing = tmp_path / "no-such-drive"
    plan = plan_sweep([COMMA2K19_DRIVE, missing], ['projection.crs=[tm,"EPSG:99999"]'])
    with ThreadPoolExecutor(max_workers=2) as ex:
        outcome = run_sweep(list(plan.jobs), ex, tmp_path)
    report = finish_sweep(plan, outcome, tmp_path)
    table = {(r["projection.crs"], r["drive"]): r for r in pq.read_table(tmp_path / "results.parquet").to_pylist()}
    assert len(table) == 4
    ok = table[("tm", COMMA2K19_DRIVE.name)]
    assert ok["status"] == "ok" and ok["error"] == "" and math.isfinite(ok["lat_rms_m"])
    bad_crs = table[("EPSG:99999", COMMA2K19_DRIVE.name)]
    assert bad_crs["status"] == "failed" and "EPSG:99999" in bad_crs["error"] and math.isnan(bad_crs["lat_rms_m"])
    for crs in ("tm", "EPSG:99999"):
        r = table[(crs, "no-such-drive")]
        assert r["status"] == "failed" and "no-such-drive" in r["error"]
    # every combination misses a drive: nothing can be ranked, and no best.toml pretends otherwise
    assert report.best is None and not (tmp_path / "best.toml").exists()
    journal = read_journal(tmp_path / JOURNAL_NAME)
    assert all(r.traceback for r in journal.results.values() if not r.ok)

    # failed jobs are finished: skipped on a re-run unless asked to retry
    with ThreadPoolExecutor(max_workers=2) as ex:
        again = run_sweep(list(plan.jobs), ex, tmp_path)
        retried = run_sweep(list(plan.jobs), ex, tmp_path, retry_failed=True)
    assert (again.n_skipped, again.n_run) == (4, 0)
    assert (retried.n_skipped, retried.n_run) == (1, 3)

    # on the real drive alone the failing value just loses
    one = plan_sweep([COMMA2K19_DRIVE], ['projection.crs=[tm,"EPSG:99999"]'])
    with ThreadPoolExecutor(max_workers=2) as ex:
        report = finish_sweep(one, run_sweep(list(one.jobs), ex, tmp_path / "one"), tmp_path / "one")
    assert report.best is not None and dict(report.best.combination) == {"projection.crs": "tm"}
    assert Params.from_toml(tmp_path / "one" / "best.toml").projection.crs == "tm"


def _invoke(args):
    return CliRunner().invoke(app, args, env={"COLUMNS": "200"})


def test_cli_random_draws_are_reproducible(tmp_path):
    grid = ["--grid", "validation.max_error_m=[0.1,0.3,0.5]", "--grid", "fusion.blend_time_s=[0.5,2.0]"]
    args = ["sweep", str(COMMA2K19_DRIVE), *grid, "--random", "3", "--seed", "1", "--workers", "2"]
    first = _invoke([*args, "--out", str(tmp_path / "a")])
    assert first.exit_code == 0, first.output
    assert "3 combination(s) (3 of 6 drawn with seed 1)" in first.output
    second = _invoke([*args, "--out", str(tmp_path / "b")])
    assert second.exit_code == 0, second.output
    assert rows(tmp_path / "a") == rows(tmp_path / "b")
    assert len(rows(tmp_path / "a")) == 3
    plan = plan_sweep([COMMA2K19_DRIVE], [grid[1], grid[3]], random_n=3, seed=1)
    swept = {(r["validation.max_error_m"], r["fusion.blend_time_s"]) for r in rows(tmp_path / "a")}
    assert swept == {tuple(v for _, v in c) for c in plan.combinations}


def test_cli_resume_says_how_many_were_skipped(tmp_path):
    args = ["sweep", str(COMMA2K19_DRIVE), "--grid", "validation.max_error_m=[0.1,0.5]", "--grid", "drift.enabled=[true,false]",
            "--objective", "coverage", "--maximize", "--workers", "2", "--out", str(tmp_path)]
    first = _invoke(args)
    assert first.exit_code == 0, first.output
    before = rows(tmp_path)
    journal = tmp_path / JOURNAL_NAME
    journal.write_text("\n".join(journal.read_text().splitlines()[:1]) + "\n")  # as if stopped after one job
    second = _invoke(args)
    assert second.exit_code == 0, second.output
    assert "skipped 1 finished job(s)" in second.output
    assert "4 jobs: 3 run, 1 skipped" in second.output
    assert rows(tmp_path) == before
    assert Params.from_toml(tmp_path / "best.toml")  # a loadable file


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--grid", "validation.max_error_m=[0.1]", "--objective", "lat_rsm_m"], "did you mean lat_rms_m"),
        (["--grid", "validation.max_eror_m=[0.1]"], "unknown parameter"),
        (["--grid", "validation.max_error_m=[0.1]", "--workers", "2", "--dask-local", "2"], "choose one engine"),
        ([], "no --grid given"),
    ],
)
def test_cli_user_errors_are_friendly(tmp_path, extra, message):
    res = _invoke(["sweep", str(COMMA2K19_DRIVE), *extra, "--out", str(tmp_path)])
    assert res.exit_code == 2, res.output
    assert message in res.output
    assert "Traceback" not in res.output
    assert not (tmp_path / JOURNAL_NAME).exists()  # nothing ran


def test_cli_missing_drive_folder_is_a_user_error(tmp_path):
    res = _invoke(["sweep", str(tmp_path / "nope"), "--grid", "validation.max_error_m=[0.1]", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "no such drive folder" in res.output


def test_scheduler_address_engine_gives_the_identical_table(plan, reference_run, tmp_path):
    """--scheduler ADDR: here the address of a small in-test cluster stands in for a remote one."""
    from distributed import LocalCluster

    out, _ = reference_run
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        execute_sweep(plan, EngineSpec("dask", address=cluster.scheduler_address), tmp_path)
    assert rows(tmp_path) == rows(out)

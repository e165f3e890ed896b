"""Sweeps at scale (issue 13.4), the behaviour half: the speed-up itself is measured in
benchmarks/throughput.py --sweep (timing does not belong in unit tests).

- 1 and 2 Dask workers give identical results, job for job;
- what crosses to a worker is the drive's path, not the drive (a few hundred bytes per job);
- workers run one thread and one BLAS thread;
- the progress line counts done and failed jobs and gives an ETA from the finished ones.
"""

from __future__ import annotations

import math
import os
import pickle
import sys
from pathlib import Path

import pytest

from rtkdr.sweep import EngineSpec, execute_sweep, plan_sweep
from rtkdr.sweep.jobs import JobResult, make_jobs
from rtkdr.sweep.progress import SweepProgress

pytest.importorskip("pyarrow")
pytest.importorskip("distributed")

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from throughput import write_bench_drive  # noqa: E402  (the benchmark's seeded drive writer)


@pytest.fixture(scope="module")
def drives(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("scaling")
    out = []
    for k in range(3):
        write_bench_drive(root / f"d{k}", minutes=0.75, seed=40 + k)
        out.append(root / f"d{k}")
    return out


def _metrics(report) -> dict[str, dict[str, float]]:
    return {r.job_id: r.metrics for r in report.outcome.results}


def test_one_and_two_dask_workers_give_identical_results(drives, tmp_path):
    plan = plan_sweep(drives, ["validation.max_error_m=[0.3,0.8]"], objective="lat_rms_m")
    one = execute_sweep(plan, EngineSpec("dask-local", workers=1), tmp_path / "one")
    two = execute_sweep(plan, EngineSpec("dask-local", workers=2), tmp_path / "two")
    assert one.outcome.n_failed == 0 == two.outcome.n_failed
    m1, m2 = _metrics(one), _metrics(two)
    assert m1.keys() == m2.keys() and len(m1) == 6
    for job_id, a in m1.items():
        b = m2[job_id]
        assert a.keys() == b.keys()
        assert all(v == b[k] or (math.isnan(v) and math.isnan(b[k])) for k, v in a.items()), job_id
    # a sensible result, not an identical failure: the fused track is within metres of the truth
    assert all(m["lat_rms_m"] < 1.0 for m in m1.values())
    assert one.best is not None and one.best.combination == two.best.combination


def test_a_job_ships_the_drive_path_not_the_drive(drives):
    job = make_jobs([drives[0]], [(("validation.max_error_m", 0.5),)])[0]
    assert job.drive_path == str(drives[0].resolve())
    assert len(pickle.dumps(job)) < 1024
    drive_bytes = sum(p.stat().st_size for p in drives[0].iterdir())
    assert drive_bytes > 100 * len(pickle.dumps(job))


def _worker_env(_: object) -> tuple[str | None, str | None]:
    return os.environ.get("OPENBLAS_NUM_THREADS"), os.environ.get("OMP_NUM_THREADS")


def test_workers_are_single_threaded():
    from rtkdr.sweep.executors import open_executor

    for spec in (EngineSpec("processes", workers=1), EngineSpec("dask-local", workers=1)):
        with open_executor(spec) as ex:
            assert ex.submit(_worker_env, None).result() == ("1", "1"), spec.kind


def _result(ok: bool) -> JobResult:
    return JobResult("j", "c", "d", "/d", (), "ok" if ok else "failed", "" if ok else "boom", 0.1)


def test_progress_counts_done_and_failed_and_estimates_the_rest():
    now = [100.0]
    p = SweepProgress(clock=lambda: now[0])
    p.start(10, 2)
    assert p.line() == "sweep: 0/10 done, 0 failed, 2 skipped (journal), ETA --"
    now[0] = 104.0
    p.add(_result(True))
    p.add(_result(False))
    # 2 jobs in 4 s: 2 s per job, 8 left -> 16 s
    assert p.eta_s == pytest.approx(16.0)
    assert p.line() == "sweep: 2/10 done, 1 failed, 2 skipped (journal), ETA 0:16"
    for _ in range(8):
        p.add(_result(True))
    assert p.eta_s == 0.0 and p.done == 10 and p.failed == 1

"""Job specs, the job function that runs in a worker, and job results.

A job is one (parameter combination, drive). What crosses to the worker is
small and picklable: the drive's *path* (the worker loads the drive itself,
so nothing big is shipped) and the parameters as an override dict. The job
function never raises for a problem of the job (bad parameter value, broken
drive folder): it returns a ``failed`` result with the error text, so one bad
job does not stop a sweep.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rtkdr.sweep.grid import Combination

STATUS_OK = "ok"
STATUS_FAILED = "failed"
JOB_ID_CHARS = 16  # 64 bits of sha256: collisions are not a concern for sweeps of any practical size


def _canonical(value: Any) -> Any:
    """JSON-able and order-stable (tuples -> lists) for hashing and the journal."""
    if isinstance(value, (tuple, list)):
        return [_canonical(v) for v in value]
    return value


def job_id_for(drive_path: str, overrides: dict[str, Any]) -> str:
    """Hash of the drive path and the sorted overrides: the same job has the same id in every run."""
    text = json.dumps([drive_path, sorted((k, _canonical(v)) for k, v in overrides.items())], separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:JOB_ID_CHARS]


def combo_id_for(combination: Combination, fixed: Combination = ()) -> str:
    """Hash of one parameter set (independent of the drive): groups a combination's rows."""
    return job_id_for("", dict(fixed) | dict(combination))


def drive_path_text(path: str | Path) -> str:
    """Absolute path, so job ids and workers do not depend on the current directory."""
    return str(Path(path).expanduser().resolve())


@dataclass(frozen=True)
class JobSpec:
    """One estimator run + evaluation: a drive and the parameter overrides to apply to it.

    ``fixed`` are the overrides shared by every job of the sweep (``--params``
    file and ``--set``), ``combination`` the swept values; both go into the
    job id, so changing the base parameters never reuses stale results.
    """

    job_id: str
    combo_id: str
    drive_path: str
    combination: Combination
    fixed: Combination = ()

    @property
    def overrides(self) -> dict[str, Any]:
        return dict(self.fixed) | dict(self.combination)

    @property
    def drive(self) -> str:
        return Path(self.drive_path).name


def make_jobs(drives: list[str | Path], combinations: list[Combination], fixed: Combination = ()) -> list[JobSpec]:
    """Every (combination, drive) pair, combination-major."""
    paths = [drive_path_text(d) for d in drives]
    jobs = []
    for combo in combinations:
        cid = combo_id_for(combo, fixed)
        for path in paths:
            jobs.append(JobSpec(job_id_for(path, dict(fixed) | dict(combo)), cid, path, combo, fixed))
    return jobs


@dataclass(frozen=True)
class JobResult:
    """What a finished job reports; one journal line, one row of the results table."""

    job_id: str
    combo_id: str
    drive: str
    drive_path: str
    combination: Combination
    status: str
    error: str
    wall_s: float
    metrics: dict[str, float] = field(default_factory=dict)
    traceback: str = ""  # journal only: where a failed job failed

    @property
    def ok(self) -> bool:
        return self.status == STATUS_OK

    def to_json(self) -> str:
        def num(v: float) -> float | None:  # strict JSON: no NaN literal
            return None if not math.isfinite(v) else v

        return json.dumps(
            {
                "job_id": self.job_id,
                "combo_id": self.combo_id,
                "drive": self.drive,
                "drive_path": self.drive_path,
                "combination": [[k, _canonical(v)] for k, v in self.combination],
                "status": self.status,
                "error": self.error,
                "wall_s": self.wall_s,
                "metrics": {k: num(v) for k, v in self.metrics.items()},
                "traceback": self.traceback,
            },
            allow_nan=False,
        )

    @classmethod
    def from_json(cls, line: str) -> "JobResult":
        d = json.loads(line)
        return cls(
            job_id=str(d["job_id"]),
            combo_id=str(d["combo_id"]),
            drive=str(d["drive"]),
            drive_path=str(d["drive_path"]),
            combination=tuple((str(k), tuple(v) if isinstance(v, list) else v) for k, v in d["combination"]),
            status=str(d["status"]),
            error=str(d["error"]),
            wall_s=float(d["wall_s"]),
            metrics={k: (math.nan if v is None else float(v)) for k, v in d["metrics"].items()},
            traceback=str(d.get("traceback", "")),
        )


def failed_result(spec: JobSpec, error: str, wall_s: float = 0.0, tb: str = "") -> JobResult:
    return JobResult(spec.job_id, spec.combo_id, spec.drive, spec.drive_path, spec.combination, STATUS_FAILED, error, wall_s, {}, tb)


def run_job(spec: JobSpec) -> JobResult:
    """Load the drive, run the estimator with the overrides, evaluate; runs inside a worker.

    Exceptions of the job are caught and returned as a failed result with
    their text (and the traceback, for the journal). ``BaseException``s such
    as ``KeyboardInterrupt`` are not: they stop the worker, not just the job.
    """
    from rtkdr.eval import evaluate_drive
    from rtkdr.io.drive import load_drive
    from rtkdr.replay import params_for_drive, run_drive
    from rtkdr.sweep.metrics import calibration_columns, evaluation_columns

    t0 = time.perf_counter()
    try:
        drive = load_drive(spec.drive_path)
        params = params_for_drive(drive, None, spec.overrides)
        result = run_drive(drive, params)
        metrics = {**evaluation_columns(evaluate_drive(result.track, drive)), **calibration_columns(result.calibration_end)}
    except Exception as exc:  # noqa: BLE001 - recorded as a failed job with its text, never dropped
        return failed_result(spec, f"{type(exc).__name__}: {exc}", time.perf_counter() - t0, traceback.format_exc())
    return JobResult(spec.job_id, spec.combo_id, spec.drive, spec.drive_path, spec.combination, STATUS_OK, "", time.perf_counter() - t0, metrics)

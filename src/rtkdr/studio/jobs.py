"""Background work for the studio: one worker thread, jobs with progress the page polls.

A run is pure Python; a thread keeps the loaded drives in memory (no reload,
no pickling) and the server still answers between the GIL's switches. Jobs run
one at a time, in order. A job's exception is kept with the job (status
``failed``, its text shown on the page), never dropped.
"""

from __future__ import annotations

import itertools
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

class JobStatus(StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


QUEUED, RUNNING, DONE, FAILED = JobStatus.QUEUED, JobStatus.RUNNING, JobStatus.DONE, JobStatus.FAILED


@dataclass
class Job:
    """One unit of background work; ``progress`` in [0, 1]. Mutated by the worker only, read by the server."""

    job_id: int
    kind: str
    label: str
    status: JobStatus = QUEUED
    progress: float = 0.0
    message: str = ""
    error: str = ""
    result: dict[str, Any] = field(default_factory=dict)
    started_s: float = float("nan")
    wall_s: float = float("nan")

    def to_json(self) -> dict[str, Any]:
        return {"job_id": self.job_id, "kind": self.kind, "label": self.label, "status": str(self.status),
                "progress": round(self.progress, 4), "message": self.message, "error": self.error, "result": self.result,
                "wall_s": None if self.wall_s != self.wall_s else round(self.wall_s, 3)}


class JobQueue:
    """Submit callables ``fn(job)``; they run on one worker thread, in order."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rtkdr-studio")
        self._jobs: dict[int, Job] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def submit(self, kind: str, label: str, fn: Callable[[Job], dict[str, Any] | None]) -> Job:
        with self._lock:
            job = Job(next(self._ids), kind, label)
            self._jobs[job.job_id] = job

        def work() -> None:
            job.status, job.started_s = RUNNING, time.perf_counter()
            try:
                job.result = fn(job) or {}
                job.progress, job.status = 1.0, DONE
            except Exception as exc:  # noqa: BLE001 - kept with the job and shown on the page
                job.error = f"{type(exc).__name__}: {exc}"
                job.message = traceback.format_exc(limit=3)
                job.status = FAILED
            job.wall_s = time.perf_counter() - job.started_s

        self._pool.submit(work)
        return job

    def get(self, job_id: int) -> Job | None:
        return self._jobs.get(job_id)

    def wait(self, job_id: int, timeout_s: float = 60.0) -> Job:
        """Block until the job has finished (tests, the CLI's first run)."""
        t_end = time.monotonic() + timeout_s
        job = self._jobs[job_id]
        while job.status in (QUEUED, RUNNING):
            if time.monotonic() > t_end:
                raise TimeoutError(f"job {job_id} ({job.label}) still {job.status} after {timeout_s:g} s")
            time.sleep(0.01)
        return job

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)

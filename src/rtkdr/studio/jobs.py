"""Background work for the studio: one worker thread, jobs with progress the page polls.

A run is pure Python; a thread keeps the loaded drives in memory (no reload,
no pickling) and the server still answers between the GIL's switches. Jobs run
one at a time, in order. A job's exception is kept with the job (status
``failed``, its text shown on the page), never dropped. A job can be cancelled:
a queued one never starts, a running one stops at its next
:meth:`Job.check_cancelled` (the run's progress callback calls it).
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
    CANCELLED = "cancelled"


QUEUED, RUNNING, DONE, FAILED, CANCELLED = (JobStatus.QUEUED, JobStatus.RUNNING, JobStatus.DONE, JobStatus.FAILED,
                                           JobStatus.CANCELLED)
ACTIVE = frozenset({QUEUED, RUNNING})


class JobCancelled(Exception):
    """Raised inside a job's work when the user cancelled it (the job ends ``cancelled``, not ``failed``)."""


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
    drive: int | None = None  # the drive slot it runs (None: every drive, run all)
    cancel_requested: bool = False

    @property
    def active(self) -> bool:
        return self.status in ACTIVE

    def check_cancelled(self) -> None:
        """Called by the work between its steps: stop here when the user cancelled."""
        if self.cancel_requested:
            raise JobCancelled(f"{self.label}: cancelled at {100 * self.progress:.0f} %")

    def to_json(self) -> dict[str, Any]:
        return {"job_id": self.job_id, "kind": self.kind, "label": self.label, "status": str(self.status),
                "progress": round(self.progress, 4), "message": self.message, "error": self.error, "result": self.result,
                "wall_s": None if self.wall_s != self.wall_s else round(self.wall_s, 3), "drive": self.drive}


class JobQueue:
    """Submit callables ``fn(job)``; they run on one worker thread, in order."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rtkdr-studio")
        self._jobs: dict[int, Job] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def submit(self, kind: str, label: str, fn: Callable[[Job], dict[str, Any] | None], drive: int | None = None) -> Job:
        with self._lock:
            job = Job(next(self._ids), kind, label, drive=drive)
            self._jobs[job.job_id] = job

        def work() -> None:
            with self._lock:
                if job.cancel_requested:  # cancelled while queued: never started
                    return
                job.status, job.started_s = RUNNING, time.perf_counter()
            try:
                job.result = fn(job) or {}
                job.progress, job.status = 1.0, DONE
            except JobCancelled as exc:
                job.message, job.status = str(exc), CANCELLED
            except Exception as exc:  # noqa: BLE001 - kept with the job and shown on the page
                job.error = f"{type(exc).__name__}: {exc}"
                job.message = traceback.format_exc(limit=3)
                job.status = FAILED
            job.wall_s = time.perf_counter() - job.started_s

        self._pool.submit(work)
        return job

    def get(self, job_id: int) -> Job | None:
        return self._jobs.get(job_id)

    def active(self) -> list[Job]:
        """The jobs queued or running, in submission order."""
        return [j for j in list(self._jobs.values()) if j.active]

    def cancel(self, job_id: int) -> Job | None:
        """Cancel a job: a queued one at once (it never starts), a running one at its next check; a finished one stays."""
        with self._lock:
            job = self._jobs.get(job_id)
            if job is None or not job.active:
                return job
            job.cancel_requested = True
            if job.status == QUEUED:
                job.status, job.message = CANCELLED, f"{job.label}: cancelled before it started"
        return job

    def wait(self, job_id: int, timeout_s: float = 60.0) -> Job:
        """Block until the job has finished (tests, the CLI's first run)."""
        t_end = time.monotonic() + timeout_s
        job = self._jobs[job_id]
        while job.active:
            if time.monotonic() > t_end:
                raise TimeoutError(f"job {job_id} ({job.label}) still {job.status} after {timeout_s:g} s")
            time.sleep(0.01)
        return job

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)

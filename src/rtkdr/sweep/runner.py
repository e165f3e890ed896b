"""Run sweep jobs on an Executor with a journal: resume after an interruption, keep failures.

Every finished job is appended to ``DIR/journal.jsonl`` as one JSON line and
flushed to disk at once, so whatever stops the sweep (Ctrl-C, a lost machine)
loses at most the jobs that were running. A re-run with the same DIR reads the
journal and skips the job ids found there (by default failed ones too: they
are finished, with their error; ``retry_failed=True`` runs them again).

A job's own errors come back as failed results from :func:`run_job`; an error
raised by the *future* means the engine lost the job (a worker died, the pool
broke). Such a job is reported failed in this run's table but not journaled,
so the next run tries it again.
"""

from __future__ import annotations

import os
from concurrent.futures import Executor, Future, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from rtkdr.sweep.jobs import JobResult, JobSpec, failed_result, run_job

JOURNAL_NAME = "journal.jsonl"
ENGINE_ERROR_PREFIX = "engine lost the job: "


class SweepInterrupted(Exception):
    """The sweep was stopped (Ctrl-C); the journal holds every job finished so far."""

    def __init__(self, n_done: int, n_pending: int, journal: Path):
        self.n_done, self.n_pending, self.journal = n_done, n_pending, journal
        super().__init__(
            f"interrupted after {n_done} of {n_pending} jobs of this run; finished jobs are in {journal}: "
            "run the same command again to resume"
        )


@dataclass(frozen=True)
class Journal:
    """What a journal file says: the last result per job id, and the lines that could not be read."""

    results: dict[str, JobResult]
    bad_lines: tuple[int, ...]  # 1-based line numbers, e.g. a line cut short by a kill


def read_journal(path: Path) -> Journal:
    results: dict[str, JobResult] = {}
    bad: list[int] = []
    if not path.exists():
        return Journal(results, ())
    with path.open(encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            if not line.strip():
                continue
            try:
                r = JobResult.from_json(line)
            except (ValueError, KeyError, TypeError):
                bad.append(number)
                continue
            results[r.job_id] = r  # a later line (a retry) replaces an earlier one
    return Journal(results, tuple(bad))


@dataclass(frozen=True)
class SweepOutcome:
    results: tuple[JobResult, ...]  # one per spec, sorted by job id
    n_jobs: int
    n_skipped: int  # found finished in the journal
    n_run: int  # run now (finished, failed or lost)
    n_lost: int  # lost by the engine (not journaled: retried next time)
    bad_journal_lines: tuple[int, ...]

    @property
    def n_failed(self) -> int:
        return sum(not r.ok for r in self.results)


class _JournalWriter:
    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        # a kill in the middle of a write leaves a line without its newline: end it, or the next line would join it
        needs_newline = path.exists() and path.stat().st_size > 0 and _last_byte(path) != b"\n"
        self._f = path.open("a", encoding="utf-8")
        if needs_newline:
            self._f.write("\n")

    def write(self, result: JobResult) -> None:
        self._f.write(result.to_json() + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


def _last_byte(path: Path) -> bytes:
    with path.open("rb") as f:
        f.seek(-1, os.SEEK_END)
        return f.read(1)


def run_sweep(
    specs: list[JobSpec],
    executor: Executor,
    out_dir: str | Path,
    *,
    retry_failed: bool = False,
    on_start: Callable[[int, int], None] | None = None,
    on_result: Callable[[JobResult], None] | None = None,
    job_fn: Callable[[JobSpec], JobResult] = run_job,
) -> SweepOutcome:
    """Run the specs not yet in the journal on ``executor``; return every spec's result.

    ``on_start(n_pending, n_skipped)`` is called once before any job is
    submitted, ``on_result(result)`` after each job is journaled (the CLI's
    progress bar). A ``KeyboardInterrupt`` (also one raised by ``on_result``)
    cancels the queued jobs and becomes :class:`SweepInterrupted`.
    ``job_fn`` must be picklable by reference (a module-level function).
    """
    out = Path(out_dir)
    journal_path = out / JOURNAL_NAME
    journal = read_journal(journal_path)
    wanted = {s.job_id for s in specs}
    if len(wanted) != len(specs):
        raise ValueError("duplicate job ids: a drive or a combination is listed twice")
    done = {
        jid: r for jid, r in journal.results.items() if jid in wanted and (r.ok or not retry_failed)
    }
    pending = [s for s in specs if s.job_id not in done]
    if on_start is not None:
        on_start(len(pending), len(done))
    results: dict[str, JobResult] = dict(done)
    n_lost = 0
    n_finished = 0
    writer = _JournalWriter(journal_path)
    futures: dict[Future, JobSpec] = {}
    try:
        futures = {executor.submit(job_fn, spec): spec for spec in pending}
        for fut in as_completed(futures):
            spec = futures[fut]
            try:
                result = fut.result()
            except Exception as exc:  # noqa: BLE001 - the engine lost it; shown as failed, retried next run
                result = failed_result(spec, f"{ENGINE_ERROR_PREFIX}{type(exc).__name__}: {exc}")
                n_lost += 1
            else:
                writer.write(result)
            results[spec.job_id] = result
            n_finished += 1
            if on_result is not None:
                on_result(result)
    except KeyboardInterrupt:
        for fut in futures:
            fut.cancel()
        raise SweepInterrupted(n_finished, len(pending), journal_path) from None
    finally:
        writer.close()
    return SweepOutcome(
        results=tuple(results[s.job_id] for s in sorted(specs, key=lambda s: s.job_id)),
        n_jobs=len(specs),
        n_skipped=len(done),
        n_run=len(pending),
        n_lost=n_lost,
        bad_journal_lines=journal.bad_lines,
    )

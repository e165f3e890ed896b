"""Where sweep jobs run: every engine is a ``concurrent.futures.Executor``.

The runner only calls ``submit`` and waits on the futures, so an engine is one
adapter: a context manager that yields an Executor and tears the engine down
afterwards. Adding another engine (e.g. a batch-queue cluster from
``dask_jobqueue``) means writing one more function like :func:`dask_scheduler`
and adding it to :data:`ENGINES`.

- ``processes``: a local :class:`~concurrent.futures.ProcessPoolExecutor`
- ``dask-local``: a ``dask.distributed.LocalCluster`` of single-threaded worker processes
- ``dask``: an existing Dask cluster, by its scheduler address (``tcp://host:8786``)
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable, ContextManager, Iterator

SCHEDULER_TIMEOUT_S = 15.0


class EngineError(RuntimeError):
    """The engine cannot be started (no Dask installed, scheduler unreachable, ...)."""


@dataclass(frozen=True)
class EngineSpec:
    """Which engine and how big: ``processes`` (workers), ``dask-local`` (workers) or ``dask`` (address)."""

    kind: str = "processes"
    workers: int | None = None
    address: str = ""

    def describe(self) -> str:
        if self.kind == "processes":
            return f"{self.workers or os.cpu_count()} local processes"
        if self.kind == "dask-local":
            return f"Dask LocalCluster, {self.workers} worker processes"
        return f"Dask cluster at {self.address}"


# One thread per worker process: the estimator is pure Python (threads would share the GIL), and a BLAS
# pool per process would put W x cores threads on the machine's cores. Dask's nanny sets the same.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C reaches the whole process group, but only the parent should act on it
    (it journals what finished, cancels the queue and stops the workers) instead of every worker
    printing a KeyboardInterrupt traceback. Also one BLAS thread (set before the job imports numpy)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for key, value in SINGLE_THREAD_ENV.items():
        os.environ.setdefault(key, value)


@contextmanager
def local_processes(workers: int | None = None) -> Iterator[Executor]:
    """A process pool; ``workers`` defaults to ``os.cpu_count()``.

    'spawn', not fork: the parent may hold threads (a Dask client, rich's
    refresh thread) and forking a threaded process can deadlock the child.
    """
    pool = ProcessPoolExecutor(
        max_workers=workers or os.cpu_count(), mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_sigint
    )
    try:
        yield pool
    except BaseException:
        # interrupted: drop the queue and stop the running jobs now rather than waiting for them
        # (they are not in the journal, so the next run does them); Python 3.11 has no public
        # way to stop the workers, hence the guarded private attribute
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
        raise
    pool.shutdown(wait=True)


def _distributed():
    try:
        import distributed
    except ImportError:
        raise EngineError("the Dask engines need dask.distributed: pip install 'rtkdr[sweep]'") from None
    return distributed


@contextmanager
def dask_local(workers: int) -> Iterator[Executor]:
    """A LocalCluster of ``workers`` single-threaded processes (the estimator is pure Python: threads would share the GIL)."""
    distributed = _distributed()
    # no dashboard: sweeps run side by side (and in tests) would fight over port 8787
    with distributed.LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        # pure=False: every submit is a new task, never deduplicated by Dask's argument hashing
        executor = client.get_executor(pure=False)
        try:
            yield executor
        finally:
            executor.shutdown(wait=False)


@contextmanager
def dask_scheduler(address: str) -> Iterator[Executor]:
    """An existing Dask cluster (``dask scheduler`` + ``dask worker ADDRESS``); workers need rtkdr and the drive paths."""
    distributed = _distributed()
    try:
        client = distributed.Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise EngineError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        executor = client.get_executor(pure=False)
        try:
            yield executor
        finally:
            executor.shutdown(wait=False)
    finally:
        client.close()


ENGINES: dict[str, Callable[[EngineSpec], ContextManager[Executor]]] = {
    "processes": lambda spec: local_processes(spec.workers),
    "dask-local": lambda spec: dask_local(spec.workers or os.cpu_count() or 1),
    "dask": lambda spec: dask_scheduler(spec.address),
}


def open_executor(spec: EngineSpec) -> ContextManager[Executor]:
    """The engine named by ``spec`` as a context manager yielding an Executor."""
    if spec.kind not in ENGINES:
        raise EngineError(f"unknown engine '{spec.kind}' (engines: {', '.join(ENGINES)})")
    return ENGINES[spec.kind](spec)

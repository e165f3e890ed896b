"""Parameter sweeps: grids of parameter sets x drives, run on any ``concurrent.futures.Executor``.

Layout: :mod:`~rtkdr.sweep.grid` (axes, cartesian product, seeded random draws),
:mod:`~rtkdr.sweep.jobs` (job specs, the job function, results),
:mod:`~rtkdr.sweep.executors` (local processes, Dask LocalCluster, a Dask scheduler),
:mod:`~rtkdr.sweep.runner` (journal, resume, failures),
:mod:`~rtkdr.sweep.results` (results table, objective, best.toml),
:mod:`~rtkdr.sweep.api` (the whole sweep), :mod:`~rtkdr.sweep.compare` (two parameter sets, one drive).
"""

from rtkdr.sweep.api import SweepPlan, SweepReport, execute_sweep, finish_sweep, plan_sweep
from rtkdr.sweep.executors import EngineError, EngineSpec, open_executor
from rtkdr.sweep.jobs import JobResult, JobSpec, run_job
from rtkdr.sweep.runner import SweepInterrupted, SweepOutcome, read_journal, run_sweep

__all__ = [
    "EngineError",
    "EngineSpec",
    "JobResult",
    "JobSpec",
    "SweepInterrupted",
    "SweepOutcome",
    "SweepPlan",
    "SweepReport",
    "execute_sweep",
    "finish_sweep",
    "open_executor",
    "plan_sweep",
    "read_journal",
    "run_job",
    "run_sweep",
]

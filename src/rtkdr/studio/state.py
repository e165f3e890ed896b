"""What a studio session holds: the loaded drives, each with its run history and baseline, and the run-all table.

The parameter edits are the page's (one set, applied to whichever drive is
run); each run keeps the overrides it was made with. Every run of a drive,
from *run* or from *run all*, joins that drive's history; the view compares
the newest run (current) with the baseline: the run pinned as baseline, else
the run before the current one. One run at a time per drive: a second one
while the first is queued or running is refused (:class:`RunRefused`, said on
the page), as is *run all* while any run is pending and a run while *run all* is.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rtkdr.core import Params
from rtkdr.io.drive import Drive, load_drive
from rtkdr.replay import params_for_drive
from rtkdr.studio.epochs import EpochReplayer
from rtkdr.studio.jobs import Job, JobCancelled, JobQueue
from rtkdr.studio.params_api import check_projection, toml_text
from rtkdr.studio.recording import StudioRun, studio_run
from rtkdr.studio.video import DriveVideo, drive_video
from rtkdr.viewer.lanes import drive_lane_map, load_lane_map

RUN_ALL_METRICS: tuple[str, ...] = ("coverage", "lat_rms_m", "lat_p95_m", "hz_rms_m", "hz_p95_m")
KEEP_RUNS = 8  # runs kept whole per drive (tracks and recordings) besides the pinned baseline; older ones keep their summary
# and at most this many speed-sensor steps in them (a kept run holds ~640 bytes a step: ~160 MB a drive; the 10.6-minute
# simulated urban-canyon drive, 31,900 steps a run, keeps 7 whole), the current run and the one before it always
MAX_KEPT_STEPS = 250_000
HISTORY_MAX = 200  # summaries kept per drive


class RunRefused(RuntimeError):
    """A run the studio will not queue now (answered 409, the text shown on the page)."""


@dataclass
class DriveSlot:
    """One loaded drive and its runs: ``runs`` oldest first (the newest is ``current``), ``history`` every run's summary."""

    slot_id: int
    path: Path
    drive: Drive
    video: DriveVideo | None
    lane_map: Any = None  # the folder's lanes.geojson (rtkdr.viewer.lanes.LaneMap), drawn under the plan
    runs: list[StudioRun] = field(default_factory=list)
    history: list[dict[str, Any]] = field(default_factory=list)
    pinned_id: int | None = None  # the run pinned as baseline (None: the run before the current one)
    replayers: dict[int, EpochReplayer] = field(default_factory=dict)
    sources: dict[int, str] = field(default_factory=dict)  # run id -> "run" | "run all"

    @property
    def current(self) -> StudioRun | None:
        return self.runs[-1] if self.runs else None

    @property
    def baseline(self) -> StudioRun | None:
        """The run the view compares the current one with: the pinned run, else the one before the current."""
        if self.pinned_id is not None and (cur := self.current) is not None and cur.run_id != self.pinned_id:
            pinned = self.run(self.pinned_id)
            if pinned is not None:
                return pinned
        return self.runs[-2] if len(self.runs) >= 2 else None

    @property
    def previous(self) -> StudioRun | None:  # the name the view's figures use for the compared run
        return self.baseline

    @property
    def baseline_pinned(self) -> bool:
        """Whether the baseline is a pinned run (the panels then name it "baseline: run N", not "previous run")."""
        base = self.baseline
        return base is not None and base.run_id == self.pinned_id

    def run(self, run_id: int) -> StudioRun | None:
        return next((r for r in self.runs if r.run_id == run_id), None)

    def add_run(self, run: StudioRun, source: str) -> None:
        """The newest run: into the history; the oldest whole runs beyond KEEP_RUNS or MAX_KEPT_STEPS dropped (never the
        pinned one, the current one or the one before it: the default baseline)."""
        self.runs.append(run)
        self.sources[run.run_id] = source
        self.history.append(run_summary(run, source))
        del self.history[:-HISTORY_MAX]

        def over() -> bool:
            return (len(self.runs) > KEEP_RUNS + (self.pinned_id is not None)
                    or sum(len(r.steps.t_s) for r in self.runs) > MAX_KEPT_STEPS)

        while over():
            drop = next((r for r in self.runs[:-2] if r.run_id != self.pinned_id), None)
            if drop is None:
                break
            self.runs.remove(drop)
        for h in self.history:
            h["kept"] = self.run(h["run_id"]) is not None

    def pin(self, run_id: int | None) -> None:
        """Pin a kept run as the baseline (None: unpin, the baseline is the run before the current again)."""
        if run_id is not None and self.run(run_id) is None:
            kept = ", ".join(str(r.run_id) for r in self.runs) or "none yet"
            raise KeyError(f"{self.drive.name}: no run {run_id} kept to pin (kept runs: {kept}; the oldest are dropped)")
        self.pinned_id = run_id

    def replayer(self, run: StudioRun) -> EpochReplayer:
        rep = self.replayers.get(run.run_id)
        if rep is None:
            rep = EpochReplayer(run.steps, run.fixes, run.result.params)
            self.replayers = {run.run_id: rep}  # only the newest run's is kept
        return rep


def run_summary(run: StudioRun, source: str) -> dict[str, Any]:
    """A run in the history: id, where it came from, when it finished (unix s), its wall time, overrides and metrics."""
    return {"run_id": run.run_id, "source": source, "finished_unix_s": time.time(), "wall_s": round(run.wall_s, 3),
            "overrides": {k: toml_text(v) for k, v in run.overrides.items()}, "metrics": dict(run.metrics), "kept": True}


def _run_in_worker(folder: str, overrides: dict[str, Any]) -> StudioRun:
    """One drive of *run all*, inside a sweep worker process: loaded, run, recorded, evaluated (run id set by the studio)."""
    drive = load_drive(folder)
    return studio_run(0, drive, params_for_drive(drive, None, overrides), overrides)


class Studio:
    """The loaded drives, the background queue, the run-all table."""

    def __init__(self, drive_paths: list[str | Path], workers: int | None = None):
        if not drive_paths:
            raise ValueError("no drive given")
        self.slots = []
        for i, p in enumerate(drive_paths):
            drive = load_drive(p)
            lanes = drive_lane_map(p)
            self.slots.append(DriveSlot(i, Path(p).resolve(), drive, drive_video(drive), load_lane_map(lanes) if lanes else None))
        self.queue = JobQueue()
        self.workers = workers or min(len(self.slots), os.cpu_count() or 1)
        self._run_ids = iter(range(1, 1 << 62))
        self._lock = threading.Lock()
        self.run_all_rows: list[dict[str, Any]] = []

    def slot(self, slot_id: int) -> DriveSlot:
        if not 0 <= slot_id < len(self.slots):
            raise KeyError(f"no drive {slot_id} (drives 0..{len(self.slots) - 1})")
        return self.slots[slot_id]

    def params_for(self, slot: DriveSlot, overrides: dict[str, Any]) -> Params:
        """The run's parameters, checked now (a bad projection.crs is refused at submission, not at the run)."""
        params = params_for_drive(slot.drive, None, overrides)
        g = slot.drive.gnss
        if g:
            check_projection({"projection.crs": params.projection.crs}, g[0].lat_deg, g[0].lon_deg)
        return params

    def pending(self, slot: DriveSlot | None = None) -> Job | None:
        """The active job that runs this drive (a run of it, or run all); slot None: any active job."""
        return next((j for j in self.queue.active() if slot is None or j.drive is None or j.drive == slot.slot_id), None)

    def _next_id(self) -> int:
        with self._lock:
            return next(self._run_ids)

    def run_now(self, slot: DriveSlot, overrides: dict[str, Any], job: Job | None = None) -> StudioRun:
        """Run one drive (in the calling thread: the worker, or startup); it becomes the drive's current run."""
        params = self.params_for(slot, overrides)

        def progress(f: float) -> None:
            if job is not None:
                job.check_cancelled()
                job.progress = 0.9 * f  # the last tenth is the evaluation
                job.message = f"replaying {slot.drive.name}: {100 * f:.0f} %"

        run = studio_run(self._next_id(), slot.drive, params, overrides, progress)
        slot.add_run(run, "run")
        return run

    def _refuse_if_busy(self, slot: DriveSlot | None) -> None:
        busy = self.pending(slot)
        if busy is not None:
            what = "run all" if busy.drive is None else f"a run of {self.slots[busy.drive].drive.name}"
            raise RunRefused(f"{what} is already {busy.status} (job {busy.job_id}, {100 * busy.progress:.0f} %): "
                             "one run at a time per drive; wait for it or cancel it")

    def submit_run(self, slot: DriveSlot, overrides: dict[str, Any]) -> Job:
        """Queue a run of the drive; refused (RunRefused) while one of it or run all is queued or running."""
        self.params_for(slot, overrides)  # refused now, not in the worker

        def work(job: Job) -> dict[str, Any]:
            run = self.run_now(slot, overrides, job)
            return {"drive": slot.slot_id, "run_id": run.run_id, "run_wall_s": round(run.wall_s, 3)}

        with self._lock:
            self._refuse_if_busy(slot)
            return self.queue.submit("run", f"run {slot.drive.name}", work, drive=slot.slot_id)

    def cancel(self, slot: DriveSlot | None) -> Job | None:
        """Cancel the active job running this drive (or run all); None when there is none."""
        job = self.pending(slot)
        return self.queue.cancel(job.job_id) if job is not None else None

    def submit_run_all(self, overrides: dict[str, Any]) -> Job:
        """Every loaded drive with the overrides, through the sweep's executor (local processes; with one worker, in turn
        in the worker thread: a pool of one process would only add its start-up).

        Each result joins its drive's history as the current run (the drive's view shows it); the table compares it
        with that drive's run before (its current run when run all started).
        """
        for slot in self.slots:
            self.params_for(slot, overrides)

        def work(job: Job) -> dict[str, Any]:
            from concurrent.futures import as_completed

            from rtkdr.sweep import EngineSpec, open_executor

            done: dict[int, StudioRun | BaseException] = {}
            if self.workers == 1:  # one worker: this thread, in turn (a process pool would only add its start-up)
                for n, slot in enumerate(self.slots, start=1):
                    try:
                        done[slot.slot_id] = studio_run(0, slot.drive, self.params_for(slot, overrides), overrides,
                                                        lambda f: job.check_cancelled())
                    except JobCancelled:
                        raise
                    except Exception as exc:  # noqa: BLE001 - the drive's row says it; the other drives go on
                        done[slot.slot_id] = exc
                    job.progress, job.message = n / len(self.slots), f"{n} of {len(self.slots)} drives done"
                return self._run_all_rows(done)
            job.message = f"starting {self.workers} worker processes"
            with open_executor(EngineSpec("processes", workers=self.workers)) as ex:
                futures = {ex.submit(_run_in_worker, str(s.path), overrides): s.slot_id for s in self.slots}
                try:
                    for n, fut in enumerate(as_completed(futures), start=1):
                        try:
                            done[futures[fut]] = fut.result()
                        except Exception as exc:  # noqa: BLE001 - the drive's row says it; the other drives go on
                            done[futures[fut]] = exc
                        job.progress = n / len(futures)
                        job.message = f"{n} of {len(futures)} drives done"
                        job.check_cancelled()
                except JobCancelled:
                    for f in futures:
                        f.cancel()
                    raise
            return self._run_all_rows(done)

        with self._lock:
            self._refuse_if_busy(None)
            return self.queue.submit("run_all", "run all drives", work, drive=None)

    def _run_all_rows(self, done: dict[int, StudioRun | BaseException]) -> dict[str, Any]:
        """Each drive's new run into its history (its view's current run); the table: its run before vs the new one."""
        rows = []
        for slot in self.slots:
            old = slot.current
            got = done[slot.slot_id]
            ok = isinstance(got, StudioRun)
            if ok:
                slot.add_run(dataclasses.replace(got, run_id=self._next_id()), "run all")
            new = slot.current.metrics if ok else {}
            rows.append({"drive": slot.drive.name, "slot": slot.slot_id, "ok": ok,
                         "error": "" if ok else f"{type(got).__name__}: {got}",
                         "old_run_id": old.run_id if old is not None else None,
                         "new_run_id": slot.current.run_id if ok else None,
                         "old": {m: (old.metrics if old is not None else {}).get(m, math.nan) for m in RUN_ALL_METRICS},
                         "new": {m: new.get(m, math.nan) for m in RUN_ALL_METRICS}})
        self.run_all_rows = rows
        return {"drives": len(rows), "ok": sum(r["ok"] for r in rows)}

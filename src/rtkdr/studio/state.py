"""What a studio session holds: the loaded drives, each with its current and previous run, and the run-all table.

The parameter edits are the studio's (one set, applied to whichever drive is
run); each run keeps the overrides it was made with.
"""

from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rtkdr.core import Params
from rtkdr.io.drive import Drive, load_drive
from rtkdr.replay import params_for_drive
from rtkdr.studio.epochs import EpochReplayer
from rtkdr.studio.jobs import Job, JobQueue
from rtkdr.studio.recording import StudioRun, studio_run
from rtkdr.studio.video import DriveVideo, drive_video
from rtkdr.viewer.lanes import drive_lane_map, load_lane_map

RUN_ALL_METRICS: tuple[str, ...] = ("coverage", "lat_rms_m", "lat_p95_m", "hz_rms_m", "hz_p95_m")


@dataclass
class DriveSlot:
    """One loaded drive and its runs (``current`` newest, ``previous`` the one before)."""

    slot_id: int
    path: Path
    drive: Drive
    video: DriveVideo | None
    lane_map: Any = None  # the folder's lanes.geojson (rtkdr.viewer.lanes.LaneMap), drawn under the plan
    current: StudioRun | None = None
    previous: StudioRun | None = None
    replayers: dict[int, EpochReplayer] = field(default_factory=dict)

    def replayer(self, run: StudioRun) -> EpochReplayer:
        rep = self.replayers.get(run.run_id)
        if rep is None:
            rep = EpochReplayer(run.steps, run.fixes, run.result.params)
            self.replayers = {run.run_id: rep}  # only the newest run's is kept
        return rep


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
        self._run_all_last: dict[str, dict[str, float]] = {}

    def slot(self, slot_id: int) -> DriveSlot:
        if not 0 <= slot_id < len(self.slots):
            raise KeyError(f"no drive {slot_id} (drives 0..{len(self.slots) - 1})")
        return self.slots[slot_id]

    def params_for(self, slot: DriveSlot, overrides: dict[str, Any]) -> Params:
        return params_for_drive(slot.drive, None, overrides)

    def run_now(self, slot: DriveSlot, overrides: dict[str, Any], job: Job | None = None) -> StudioRun:
        """Run one drive (in the calling thread: the worker, or startup); current becomes previous."""
        params = self.params_for(slot, overrides)

        def progress(f: float) -> None:
            if job is not None:
                job.progress = 0.9 * f  # the last tenth is the evaluation
                job.message = f"replaying {slot.drive.name}: {100 * f:.0f} %"

        with self._lock:
            run_id = next(self._run_ids)
        run = studio_run(run_id, slot.drive, params, overrides, progress)
        slot.previous, slot.current = slot.current, run
        return run

    def submit_run(self, slot: DriveSlot, overrides: dict[str, Any]) -> Job:
        def work(job: Job) -> dict[str, Any]:
            run = self.run_now(slot, overrides, job)
            return {"drive": slot.slot_id, "run_id": run.run_id, "run_wall_s": round(run.wall_s, 3)}

        return self.queue.submit("run", f"run {slot.drive.name}", work)

    def submit_run_all(self, overrides: dict[str, Any]) -> Job:
        """Every loaded drive with the overrides, through the sweep's executor (local processes)."""

        def work(job: Job) -> dict[str, Any]:
            from concurrent.futures import as_completed

            from rtkdr.sweep import EngineSpec, open_executor, run_job
            from rtkdr.sweep.jobs import make_jobs

            specs = make_jobs([str(s.path) for s in self.slots], [()], tuple(sorted(overrides.items())))
            results = {}
            job.message = f"starting {self.workers} worker processes"
            with open_executor(EngineSpec("processes", workers=self.workers)) as ex:
                futures = [ex.submit(run_job, spec) for spec in specs]
                for n, fut in enumerate(as_completed(futures), start=1):
                    r = fut.result()
                    results[r.drive_path] = r
                    job.progress = n / len(futures)
                    job.message = f"{n} of {len(futures)} drives done"
            rows = []
            for slot in self.slots:
                r = results[str(slot.path)]
                key = str(slot.path)
                old = self._run_all_last.get(key)
                if old is None and slot.current is not None:
                    old = slot.current.metrics
                new = r.metrics if r.ok else {}
                rows.append({"drive": slot.drive.name, "slot": slot.slot_id, "ok": r.ok, "error": r.error,
                             "old": {m: (old or {}).get(m, math.nan) for m in RUN_ALL_METRICS},
                             "new": {m: new.get(m, math.nan) for m in RUN_ALL_METRICS}})
                if r.ok:
                    self._run_all_last[key] = new
            self.run_all_rows = rows
            return {"drives": len(rows)}

        return self.queue.submit("run_all", "run all drives", work)

"""Two runs of one drive compared: the difference plot's series and the run history's rows.

The difference is ``|lateral error of the current run| - |lateral error of
the baseline|`` at every reference epoch (m; below zero the current run is
closer to the reference), along the reference's cumulative distance, on the
plane the lateral panel uses. Epochs where either run has no position are
left out (counted in ``n_missing``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rtkdr.eval.metrics import error_series
from rtkdr.io.drive import Drive
from rtkdr.studio.figures import PREVIOUS
from rtkdr.studio.recording import StudioRun
from rtkdr.viewer import html as vh


def lateral_difference(drive: Drive, current: StudioRun, baseline: StudioRun, max_points: int = vh.MAX_POINTS) -> dict[str, Any] | None:
    """The difference plot's series (distance_m, diff_m and t_s, the drive clock), or None without a reference."""
    ref = drive.reference
    if ref is None or not len(ref.t_s):
        return None
    plane = vh.view_plane(drive)
    cur = error_series(current.result.track, ref, plane)
    base = error_series(baseline.result.track, ref, plane)
    diff = np.abs(cur.lateral_m) - np.abs(base.lateral_m)
    ok = np.isfinite(diff)
    idx = np.flatnonzero(ok)
    idx = idx[vh.decimation_index(len(idx), max_points)]
    return {"current_run_id": current.run_id, "baseline_run_id": baseline.run_id,
            "distance_m": vh._r(cur.distance_m[idx], 2), "diff_m": vh._r(diff[idx], 3), "t_s": vh._r(ref.t_s[idx], 3),
            "n_missing": int((~ok).sum()), "max_abs_m": float(np.max(np.abs(diff[ok]))) if ok.any() else 0.0}


def param_diff(overrides: dict[str, str], against: dict[str, str]) -> list[dict[str, str]]:
    """The keys where a run's overrides differ from another's (both as text; a key missing means its default)."""
    keys = sorted(set(overrides) | set(against))
    return [{"key": k, "was": against.get(k, "default"), "now": overrides.get(k, "default")}
            for k in keys if overrides.get(k) != against.get(k)]


def relabel(obj: Any, old: str, new: str) -> Any:
    """A figure / view payload with a track's name (a trace's name or legend group, a cursor track's name, a name in a
    list) said differently; names that begin with ``old`` (``"previous run: mode"``) keep their rest."""
    if isinstance(obj, dict):
        return {k: (new + v[len(old):] if k in ("name", "legendgroup") and isinstance(v, str) and v.startswith(old)
                    else relabel(v, old, new)) for k, v in obj.items()}
    if isinstance(obj, list):
        return [new if v == old else relabel(v, old, new) for v in obj]
    return obj


def name_pinned_baseline(payload: Any, slot) -> Any:
    """The payload with the compared run named "baseline: run N" when it is a pinned run (the figures call it
    "previous run", which it is only when nothing is pinned). slot: a :class:`rtkdr.studio.state.DriveSlot`."""
    if not slot.baseline_pinned:
        return payload
    return relabel(payload, PREVIOUS, f"baseline: run {slot.baseline.run_id}")

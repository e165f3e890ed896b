"""Paper 3.3 for one GNSS fix: the engine's own record of why it was (not) applied, and its interval DR drawn.

The numbers are the engine's (issue 27): every step's diagnostics carry the
record of the last fix decided on (``StepOutput.fix_*``, ``validation_*``,
``gate_mahalanobis2``; :data:`rtkdr.core.types.VALIDATION_BASE_KINDS`), and
the run's recording (:mod:`rtkdr.studio.recording`) keeps them per step. A fix
is matched to its record by its stamp (``fix_t_s``). The trust window (3.3
step 5: the last ``validation.consecutive_epochs`` epochs) is the records of
the validated epochs before it, each with its own error and threshold.

Only the drawing is rebuilt here: the interval-DR path from the engine's base
point along the engine's base heading over the odometry replayed from the
recorded steps (:func:`odometry`, as ``Engine._speed_step`` steps it). Its end
lies within a few millimetres of where the engine's replay ended (the
difference is reported, ``drawn_vs_engine_m``).

A fix decided in the same step as a newer one (several fixes released by one
speed step) has no record of its own: it is said so, never guessed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.core import Params
from rtkdr.core.dr import dr_step
from rtkdr.core.types import VALIDATION_BASE_KINDS, Reason
from rtkdr.studio.recording import FixRecord, StepColumns

STD_DEFAULT_KEYS = {1: "std_single_m", 2: "std_dgnss_m", 4: "std_fixed_m", 5: "std_float_m"}


@dataclass(frozen=True)
class Odometry:
    """Pure-DR poses at the step times (plane frame of the run, m, rad from grid east) and the cumulative distance [m]."""

    t_s: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    yaw_rad: np.ndarray
    dist_m: np.ndarray

    def at(self, t_s: float) -> tuple[float, float, float, float] | None:
        """(east, north, yaw, dist) linearly interpolated at t_s, None outside the steps."""
        t = self.t_s
        if not len(t) or not t[0] <= t_s <= t[-1]:
            return None
        return tuple(float(np.interp(t_s, t, a)) for a in (self.east_m, self.north_m, self.yaw_rad, self.dist_m))  # type: ignore[return-value]


def odometry(steps: StepColumns) -> Odometry:
    """3.2 real-time DR over the recorded steps (trapezoid distance x scale, eq. (2) slope, yaw rate - offset)."""
    n = len(steps.t_s)
    e, no, y, d = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    east = north = yaw = dist = 0.0
    t, v, scale, slope = steps.t_s, steps.speed_mps, steps.wheel_scale, steps.slope_rad
    off, raw, still = steps.yaw_offset_rps, steps.yaw_raw_rps, steps.standstill
    for k in range(1, n):
        dt = t[k] - t[k - 1]
        if dt > 0.0:
            step = 0.5 * (v[k - 1] + v[k]) * dt * scale[k - 1]
            rate = raw[k] - off[k - 1] if math.isfinite(raw[k]) else 0.0
            east, north, yaw = dr_step(east, north, yaw, step * math.cos(slope[k - 1]), 0.0 if still[k] else rate * dt)
            dist += abs(step)
        e[k], no[k], y[k], d[k] = east, north, yaw, dist
    return Odometry(t.copy(), e, no, y, d)


@dataclass(frozen=True)
class WindowEpoch:
    """One epoch of the trust window (the engine's record): its fix, error and threshold [m], and whether it passed."""

    index: int
    t_s: float
    error_m: float
    threshold_m: float
    passed: bool


@dataclass(frozen=True)
class EpochReplay:
    """One fix as the engine decided it (see the module docstring); plane metres, radians, seconds (engine clock)."""

    index: int
    t_s: float
    fix: int
    east_m: float
    north_m: float
    recorded: bool  # False: decided in the same step as a newer fix, no record of its own
    record_step: int  # the step whose diagnostics hold this fix's record (-1: none)
    std_m: float
    std_assumed: bool  # True: the fix type's default (gnss.std_*), the receiver reported none
    std_source: str
    base_kind: str  # VALIDATION_BASE_KINDS
    base_index: int | None  # the base epoch's fix (None: no base, or not found among the fixes)
    base_t_s: float
    base_age_s: float
    base_east_m: float
    base_north_m: float
    base_yaw_rad: float
    fit_points: int  # fixes in the curve fit of the base's GPS heading (0: no GPS heading)
    fit_span_s: float
    fit_points_east_m: tuple[float, ...]
    fit_points_north_m: tuple[float, ...]
    distance_m: float
    error_m: float
    error_fused_heading_m: float
    threshold_m: float
    agrees: bool | None  # this epoch's error under its threshold (None: not validated)
    window: tuple[WindowEpoch, ...]  # the trust window, oldest first, this epoch last
    window_passed: int
    window_needed: int
    trusted: bool | None
    gate_d2: float  # Kalman fusion: squared Mahalanobis distance of the fix (nan: not gated)
    gate_chi2: float
    graph_residual_sigma: float  # fusion.method = graph: the fix's whitened residual at the update after it (nan: not used)
    graph_weight: float  # ... its robust (Cauchy) weight there, 0 when left out (nan: another fusion)
    reason: str  # "" applied
    label: str  # what happened, in words
    path_east_m: tuple[float, ...]  # interval DR drawn from the base to this fix, at the step times
    path_north_m: tuple[float, ...]
    base_fused_yaw_rad: float  # the fused heading at the base, replayed too (paper fusion; nan: not replayed)
    path_fused_east_m: tuple[float, ...]  # ... and its path
    path_fused_north_m: tuple[float, ...]
    drawn_vs_engine_m: float  # |drawn end - fix| minus the engine's error (the drawing's own error)
    notes: tuple[str, ...]


def _f(a: np.ndarray, j: int) -> float:
    return float(a[j]) if j >= 0 else math.nan


def label_of(reason: str, error_m: float, threshold_m: float, base_kind: str, passed: int, window: int, needed: int,
             gate_d2: float, gate_chi2: float, recorded: bool) -> str:
    """What happened to a fix, in words (the engine's reason, made specific by its record)."""
    if not recorded:
        return "decided in the same step as a newer fix: no record of its own"
    if reason == Reason.NONE:
        return f"applied (trusted: {passed} of {needed} epochs agree)" if window else "applied"
    if reason == Reason.NOT_TRUSTED:
        if base_kind == "none" or not math.isfinite(error_m):
            return f"not validated at this epoch: no base epoch with a heading ({passed} of {needed} epochs agree)"
        if not error_m < threshold_m:
            return f"interval DR disagrees at this epoch: {error_m:.3f} m >= threshold {threshold_m:.3f} m"
        return f"not yet validated: {passed} of {needed} epochs agree (this one does: {error_m:.3f} < {threshold_m:.3f} m)"
    if reason == Reason.GATE and math.isfinite(gate_d2):
        return f"innovation gate: Mahalanobis^2 {gate_d2:.1f} > ekf.gate_chi2 {gate_chi2:g}"
    return str(reason)


class EpochReplayer:
    """Every fix of one run matched to the engine's record (odometry built once, for the drawings)."""

    def __init__(self, steps: StepColumns, fixes: FixRecord, params: Params):
        self.steps, self.fixes, self.params = steps, fixes, params
        self.odo = odometry(steps)
        n = len(steps.t_s)
        arrived = np.clip(fixes.steps_before - 1, 0, max(n - 1, 0))
        latency = steps.gnss_latency_s[arrived] if n else np.zeros(len(fixes.t_s))
        self.t_valid = fixes.t_s - np.where(np.isfinite(latency), latency, params.gnss.latency_s)
        self.decision_step = self._decision_steps()
        self.record_step = self._record_steps()
        self.validated = self._validated()

    def _decision_steps(self) -> np.ndarray:
        """The step that handled each fix: the first one at/after its time of validity, not before it arrived."""
        t = self.steps.t_s
        if not len(t):
            return np.full(len(self.t_valid), -1)
        j = np.maximum(np.searchsorted(t, self.t_valid, side="left"), self.fixes.steps_before)
        return np.where(j < len(t), j, -1)

    def _record_steps(self) -> np.ndarray:
        """Per fix the first step whose record is this fix's (``fix_t_s`` == its stamp), -1 when none is."""
        ft = self.steps.fix_diag["fix_t_s"]
        out = np.full(len(self.fixes.t_s), -1)
        if not len(ft):
            return out
        new = np.flatnonzero(np.concatenate([[np.isfinite(ft[0])], (ft[1:] != ft[:-1]) & np.isfinite(ft[1:])]))
        stamps = ft[new]
        order = np.argsort(stamps, kind="stable")
        pos = np.searchsorted(stamps[order], self.fixes.t_s)
        ok = pos < len(order)
        cand = np.where(ok, order[np.minimum(pos, len(order) - 1)], 0)
        hit = ok & (np.abs(stamps[cand] - self.fixes.t_s) < 1e-9) if len(stamps) else np.zeros(len(out), bool)
        out[hit] = new[cand[hit]]
        return out

    def _validated(self) -> np.ndarray:
        """Fixes whose record has a validation (they joined the trust window), in time order."""
        w = self.steps.fix_diag["validation_window"]
        j = self.record_step
        return np.flatnonzero((j >= 0) & np.isfinite(w[np.maximum(j, 0)]))

    def engine_decision(self, i: int) -> tuple[float, bool | None, str]:
        """(validation error [m], trusted, reason) at the step that handled fix i."""
        j = int(self.record_step[i]) if self.record_step[i] >= 0 else int(self.decision_step[i])
        if j < 0:
            return math.nan, None, "after the last step: never handled"
        s = self.steps
        return float(s.validation_error_m[j]), bool(s.gnss_trusted[j]), str(s.gnss_reject_reason[j])

    def rejected(self) -> list[int]:
        """Fixes the engine did not apply (any reason), in time order."""
        return [i for i in range(len(self.t_valid)) if self.decision_step[i] >= 0 and self.engine_decision(i)[2]]

    def nearest(self, t_s: float) -> int:
        """Index of the fix nearest to t_s (its stamp)."""
        if not len(self.fixes.t_s):
            raise ValueError("the run has no GNSS fixes")
        return int(np.argmin(np.abs(self.fixes.t_s - t_s)))

    def _assumed_std(self, i: int) -> str:
        key = STD_DEFAULT_KEYS.get(int(self.fixes.fix[i]), "std_single_m")
        return f"assumed: gnss.{key} = {getattr(self.params.gnss, key):g} m (the receiver reported no std)"

    def _window(self, i: int) -> tuple[WindowEpoch, ...]:
        """The trust window ending at fix i: the last consecutive_epochs validated epochs up to it."""
        k = int(np.searchsorted(self.validated, i, side="right"))
        if not k or self.validated[k - 1] != i:
            return ()
        s = self.steps
        out = []
        for m in self.validated[max(0, k - self.params.validation.consecutive_epochs):k]:
            j = int(self.record_step[m])
            err, thr = float(s.validation_error_m[j]), float(s.validation_threshold_m[j])
            out.append(WindowEpoch(int(m), float(self.fixes.t_s[m]), err, thr, bool(err < thr)))
        return tuple(out)

    def _base_index(self, i: int, age_s: float) -> int | None:
        if not math.isfinite(age_s):
            return None
        k = int(np.argmin(np.abs(self.t_valid - (self.t_valid[i] - age_s))))
        return k if abs(self.t_valid[k] - (self.t_valid[i] - age_s)) < 0.02 else None

    def _path(self, i: int, age_s: float, e0: float, n0: float, yaw0: float) -> tuple[list[float], list[float]]:
        """The interval-DR path from the base point along yaw0 over the odometry, at the step times."""
        o = self.odo
        t1 = float(self.t_valid[i])
        ob, pi = o.at(t1 - age_s), o.at(t1)
        if ob is None or pi is None or not all(map(math.isfinite, (e0, n0, yaw0))):
            return [], []
        k0, k1 = np.searchsorted(o.t_s, [t1 - age_s, t1], side="right")
        c, s = math.cos(yaw0 - ob[2]), math.sin(yaw0 - ob[2])
        de = np.concatenate([[ob[0]], o.east_m[k0:k1], [pi[0]]]) - ob[0]
        dn = np.concatenate([[ob[1]], o.north_m[k0:k1], [pi[1]]]) - ob[1]
        return (e0 + c * de - s * dn).tolist(), (n0 + s * de + c * dn).tolist()

    def replay(self, i: int) -> EpochReplay:
        p, fx, s = self.params, self.fixes, self.steps
        d = s.fix_diag
        j = int(self.record_step[i])
        recorded = j >= 0
        notes: list[str] = []
        std_rep = _f(d["fix_std_reported"], j)
        std_assumed = std_rep == 0.0
        std = _f(d["fix_std_m"], j)
        std_source = self._assumed_std(i) if std_assumed else ("the receiver's (floored at gnss.min_std_m)" if recorded else "-")
        kind_code = _f(d["validation_base_kind"], j)
        base_kind = VALIDATION_BASE_KINDS[int(kind_code)] if math.isfinite(kind_code) else "-"
        age = _f(d["validation_base_age_s"], j)
        base = self._base_index(i, age)
        e0, n0, yaw0 = _f(d["validation_base_east_m"], j), _f(d["validation_base_north_m"], j), _f(d["validation_base_yaw_rad"], j)
        fit_n = _f(d["validation_fit_points"], j)
        fit_points = int(fit_n) if math.isfinite(fit_n) else 0
        fit_idx = list(range(base - fit_points // 2, base - fit_points // 2 + fit_points)) if base is not None and fit_points else []
        fit_idx = [k for k in fit_idx if 0 <= k < len(fx.t_s)]
        err = _f(s.validation_error_m, j) if math.isfinite(kind_code) else math.nan
        thr = _f(s.validation_threshold_m, j) if math.isfinite(kind_code) else math.nan
        window = self._window(i)
        passed_f = _f(d["validation_passed"], j)  # the engine's own count
        passed = int(passed_f) if math.isfinite(passed_f) else sum(w.passed for w in window)
        if math.isfinite(passed_f) and passed != sum(w.passed for w in window):
            notes.append("an epoch of the trust window has no record of its own (shared a step): its row is missing")
        reason = str(s.gnss_reject_reason[j]) if recorded else self.engine_decision(i)[2]
        trusted = bool(s.gnss_trusted[j]) if recorded else None
        gate = _f(d["gate_mahalanobis2"], j)
        pe, pn = self._path(i, age, e0, n0, yaw0)
        yaw_f = _f(d["validation_base_fused_yaw_rad"], j)
        fe, fn = self._path(i, age, e0, n0, yaw_f) if math.isfinite(yaw_f) else ([], [])
        # the engine kept the worse of the two replays (the fused heading's only with the paper fusion)
        ends = [math.hypot(a[-1] - fx.east_m[i], b[-1] - fx.north_m[i]) for a, b in ((pe, pn), (fe, fn)) if a]
        drawn = abs(max(ends) - err) if ends and math.isfinite(err) and (fe or not math.isfinite(yaw_f)) else math.nan
        if base is None and math.isfinite(age):
            notes.append("the base epoch's fix is not among the recorded fixes")
        if not recorded:
            notes.append("several fixes were released by one speed step; the step's record holds the newest")
        label = label_of(reason, err, thr, base_kind, passed, len(window), p.validation.consecutive_epochs, gate,
                         p.ekf.gate_chi2, recorded)
        return EpochReplay(
            index=i, t_s=float(fx.t_s[i]), fix=int(fx.fix[i]), east_m=float(fx.east_m[i]), north_m=float(fx.north_m[i]),
            recorded=recorded, record_step=j, std_m=std, std_assumed=std_assumed, std_source=std_source,
            base_kind=base_kind, base_index=base, base_t_s=float(fx.t_s[base]) if base is not None else math.nan,
            base_age_s=age, base_east_m=e0, base_north_m=n0, base_yaw_rad=yaw0, fit_points=fit_points,
            fit_span_s=_f(d["validation_fit_span_s"], j),
            fit_points_east_m=tuple(float(fx.east_m[k]) for k in fit_idx), fit_points_north_m=tuple(float(fx.north_m[k]) for k in fit_idx),
            distance_m=_f(d["validation_distance_m"], j), error_m=err, error_fused_heading_m=_f(d["validation_error_fused_m"], j),
            threshold_m=thr, agrees=bool(err < thr) if math.isfinite(err) else None, window=window, window_passed=passed,
            window_needed=p.validation.consecutive_epochs, trusted=trusted, gate_d2=gate, gate_chi2=p.ekf.gate_chi2,
            graph_residual_sigma=self._graph(i)[0], graph_weight=self._graph(i)[1],
            reason=reason, label=label, path_east_m=tuple(pe), path_north_m=tuple(pn), base_fused_yaw_rad=yaw_f,
            path_fused_east_m=tuple(fe), path_fused_north_m=tuple(fn), drawn_vs_engine_m=drawn, notes=tuple(notes),
        )

    def _graph(self, i: int) -> tuple[float, float]:
        """(residual [sigma], weight) the causal graph gave fix i: recorded from the node update after the engine's
        decision, so on a later step of the same record (the first finite one while fix_t_s is this fix's)."""
        d = self.steps.fix_diag
        j = int(self.record_step[i])
        if j < 0 or "graph_weight" not in d:
            return math.nan, math.nan
        ft, w, r = d["fix_t_s"], d["graph_weight"], d["graph_residual_sigma"]
        for k in range(j, len(ft)):
            if ft[k] != ft[j]:
                break
            if math.isfinite(w[k]):
                return float(r[k]), float(w[k])
        return math.nan, math.nan

    def table(self, only_rejected: bool = True) -> dict[str, list]:
        """Columns over the fixes (the not-applied ones by default): the debugger's sortable table."""
        s, d = self.steps, self.steps.fix_diag
        idx = self.rejected() if only_rejected else list(range(len(self.fixes.t_s)))
        cols: dict[str, list] = {k: [] for k in ("index", "t_s", "fix", "reason", "label", "error_m", "threshold_m", "passed",
                                                  "gate_d2", "std_m", "std_assumed", "graph_weight")}
        n_k = self.params.validation.consecutive_epochs
        for i in idx:
            j = int(self.record_step[i])
            kind = _f(d["validation_base_kind"], j)
            err = _f(s.validation_error_m, j) if math.isfinite(kind) else math.nan
            thr = _f(s.validation_threshold_m, j) if math.isfinite(kind) else math.nan
            pf = _f(d["validation_passed"], j)
            passed = int(pf) if math.isfinite(pf) else 0
            reason = self.engine_decision(i)[2]
            base_kind = VALIDATION_BASE_KINDS[int(kind)] if math.isfinite(kind) else "-"
            gate = _f(d["gate_mahalanobis2"], j)
            for k, v in (("index", i), ("t_s", float(self.fixes.t_s[i])), ("fix", int(self.fixes.fix[i])), ("reason", reason),
                         ("label", label_of(reason, err, thr, base_kind, passed, n_k, n_k, gate, self.params.ekf.gate_chi2, j >= 0)),
                         ("error_m", err), ("threshold_m", thr), ("passed", passed), ("gate_d2", gate),
                         ("std_m", _f(d["fix_std_m"], j)), ("std_assumed", _f(d["fix_std_reported"], j) == 0.0),
                         ("graph_weight", self._graph(i)[1])):
                cols[k].append(v)
        return cols

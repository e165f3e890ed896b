"""Paper 3.3 for one GNSS epoch, replayed outside the engine from a run's recording.

The engine keeps its epoch ring to itself, so the studio rebuilds what a
validation looked at from the run's own records (:mod:`rtkdr.studio.recording`)
with the public pieces of :mod:`rtkdr.core`:

1. the odometry: pure DR from (0, 0, 0) over the recorded speed-sensor steps
   with the calibration the run had at each step (``wheel_scale``,
   ``slope_rad``, ``yaw_offset_rps``; heading held at standstill), as
   ``Engine._speed_step`` does (:func:`rtkdr.core.dr.dr_step`);
2. the odometry pose at each fix's time of validity (``t`` minus the latency in use, ``gnss_latency_s``);
3. the base: the newest earlier epoch at least ``validation.lookback_s`` old
   with a usable fit heading (:func:`rtkdr.core.validation.fit_heading`): the
   paper's 5 fixes centred on it, or with the Kalman fusion the window that
   reaches back until its driven distance suits the fixes' std (issue 11);
4. interval DR: the epoch-to-epoch increments (:func:`rtkdr.core.dr.relative_increment`)
   replayed from the base fix and its fit heading (:func:`rtkdr.core.validation.interval_dr_error_m`),
   and the error against the fix (the paper fusion also replays from the fused
   heading at the base and keeps the worse), beside the threshold
   ``max_error_m + error_per_m x distance`` (+ with the Kalman fusion the fixes' std
   and the base heading's std over the distance);
5. the engine's own decision at the step that handled the fix: its recorded
   ``validation_error_m``, ``gnss_trusted`` and ``gnss_reject_reason``.

What the engine does and this does not (so the two errors can differ by a
little): the ring's skipped fixes (too old, time not increasing), the lever
arm and standstill bases. The latency in use and the filter's offset/scale std
(in the Kalman threshold) come from the engine's step outputs
(``gnss_latency_s``, ``yaw_offset_std_rps``, ``wheel_scale_std``). Both errors
are shown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtkdr.core import Params
from rtkdr.core.dr import dr_step, relative_increment
from rtkdr.core.validation import fit_heading, interval_dr_error_m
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
    e = np.zeros(n)
    no = np.zeros(n)
    y = np.zeros(n)
    d = np.zeros(n)
    east = north = yaw = dist = 0.0
    t, v, scale, slope = steps.t_s, steps.speed_mps, steps.wheel_scale, steps.slope_rad
    off, raw, still = steps.yaw_offset_rps, steps.yaw_raw_rps, steps.standstill
    for k in range(1, n):
        dt = t[k] - t[k - 1]
        if not dt > 0.0:
            e[k], no[k], y[k], d[k] = east, north, yaw, dist
            continue
        step = 0.5 * (v[k - 1] + v[k]) * dt * scale[k - 1]
        rate = raw[k] - off[k - 1] if math.isfinite(raw[k]) else 0.0
        dyaw = 0.0 if still[k] else rate * dt
        east, north, yaw = dr_step(east, north, yaw, step * math.cos(slope[k - 1]), dyaw)
        dist += abs(step)
        e[k], no[k], y[k], d[k] = east, north, yaw, dist
    return Odometry(t.copy(), e, no, y, d)


@dataclass(frozen=True)
class EpochReplay:
    """One epoch's validation as replayed (see the module docstring); plane metres, radians, seconds (engine clock)."""

    index: int
    t_s: float
    fix: int
    east_m: float
    north_m: float
    std_m: float
    base_index: int | None
    base_t_s: float
    fit_heading_rad: float  # grid yaw of the base's 5-point fit (nan: no base)
    fit_speed_mps: float
    fit_points_east_m: tuple[float, ...]
    fit_points_north_m: tuple[float, ...]
    path_east_m: tuple[float, ...]  # interval DR from the base to this epoch, at the step times
    path_north_m: tuple[float, ...]
    fused_heading_rad: float  # the fused heading at the base (paper fusion: replayed too, the worse error kept; nan: not used)
    error_gps_heading_m: float
    error_fused_heading_m: float
    path_fused_east_m: tuple[float, ...]
    path_fused_north_m: tuple[float, ...]
    distance_m: float
    error_m: float
    threshold_m: float
    agrees: bool | None
    engine_error_m: float
    engine_trusted: bool | None
    engine_reason: str
    decision: str
    notes: tuple[str, ...]


class EpochReplayer:
    """Replays any epoch of one run (odometry built once)."""

    def __init__(self, steps: StepColumns, fixes: FixRecord, params: Params):
        self.steps, self.fixes, self.params = steps, fixes, params
        self.odo = odometry(steps)
        # the latency in use when the fix arrived (configured + learned: the engine outputs it at every step)
        arrived = np.clip(fixes.steps_before - 1, 0, max(len(steps.t_s) - 1, 0))
        latency = steps.gnss_latency_s[arrived] if len(steps.t_s) else np.zeros(len(fixes.t_s))
        self.t_valid = fixes.t_s - np.where(np.isfinite(latency), latency, params.gnss.latency_s)
        ok = np.isfinite(fixes.east_m) & np.isfinite(fixes.north_m)
        if len(self.odo.t_s):
            ok &= (self.t_valid >= self.odo.t_s[0]) & (self.t_valid <= self.odo.t_s[-1])
        self.usable = ok
        self.decision_step = self._decision_steps()

    def _decision_steps(self) -> np.ndarray:
        """The step that handled each fix: the first one at/after its time of validity, not before it arrived."""
        t = self.steps.t_s
        if not len(t):
            return np.full(len(self.t_valid), -1)
        j = np.searchsorted(t, self.t_valid, side="left")
        j = np.maximum(j, self.fixes.steps_before)
        return np.where(j < len(t), j, -1)

    def engine_decision(self, i: int) -> tuple[float, bool | None, str]:
        j = int(self.decision_step[i])
        if j < 0:
            return math.nan, None, "after the last step: never handled"
        s = self.steps
        return float(s.validation_error_m[j]), bool(s.gnss_trusted[j]), str(s.gnss_reject_reason[j])

    def rejected(self) -> list[int]:
        """Fixes the engine did not apply (any reason), in time order."""
        return [i for i in range(len(self.t_valid)) if self.decision_step[i] >= 0 and str(self.steps.gnss_reject_reason[self.decision_step[i]])]

    def nearest(self, t_s: float) -> int:
        """Index of the fix nearest to t_s (its stamp)."""
        if not len(self.fixes.t_s):
            raise ValueError("the run has no GNSS fixes")
        return int(np.argmin(np.abs(self.fixes.t_s - t_s)))

    def _std(self, i: int) -> float:
        g = self.params.gnss
        s = self.fixes.h_std_m[i]
        if not (math.isfinite(s) and s >= 0):
            s = getattr(g, STD_DEFAULT_KEYS.get(int(self.fixes.fix[i]), "std_single_m"))
        return max(float(s), g.min_std_m)

    def _fit(self, idx: list[int]):
        vp = self.params.validation
        tv = self.t_valid
        fit = fit_heading([tv[k] for k in idx], [self.fixes.east_m[k] for k in idx], [self.fixes.north_m[k] for k in idx])
        if not (fit.speed_mps >= vp.min_speed_mps and fit.span_m >= vp.min_baseline_m and math.isfinite(fit.course_rad)):
            return None, f"too slow or too short (fit {fit.speed_mps:.2f} m/s over {fit.span_m:.2f} m)"
        return fit, ""

    def _heading_paper(self, j: int, newest: int):
        """The paper fusion: the last fit_points fixes when j is their middle one."""
        vp, gp = self.params.validation, self.params.gnss
        half = vp.fit_points // 2
        idx = list(range(j - half, j - half + vp.fit_points))
        if idx[0] < 0 or idx[-1] > newest:
            return None, "not enough fixes around it yet"
        if not all(self.usable[k] for k in idx):
            return None, "a fix of the window is unusable"
        if any(int(self.fixes.fix[k]) not in gp.heading_fixes for k in idx):
            return None, "a fix type of the window gives no heading"
        tv = self.t_valid
        if any(tv[b] - tv[a] > gp.max_epoch_gap_s for a, b in zip(idx, idx[1:])):
            return None, "a gap in the window"
        fit, why = self._fit(idx)
        if fit is None:
            return None, why
        std = self._std(j)
        if math.isfinite(self.fixes.h_std_m[j]) and math.sqrt(2.0) * std / fit.span_m > math.radians(vp.max_heading_noise_deg):
            return None, "heading noise of the fit above validation.max_heading_noise_deg"
        return (fit, idx, math.nan), ""

    def _window_ekf(self, n: int) -> list[int] | None:
        """The Kalman fusion's heading window when fix n is the newest (Engine._fit_heading, issue 11)."""
        vp, gp = self.params.validation, self.params.gnss
        if n < 2 or not self.usable[n] or int(self.fixes.fix[n]) not in gp.heading_fixes:
            return None
        tv, fixes, odo = self.t_valid, self.fixes, self.odo
        dist_n = float(np.interp(tv[n], odo.t_s, odo.dist_m))
        noise = math.tan(math.radians(vp.max_heading_noise_deg))
        std = self._std(n)
        k = 1
        nxt = n
        for m in range(n - 1, -1, -1):
            if not self.usable[m]:
                continue
            if tv[nxt] - tv[m] > gp.max_epoch_gap_s or int(fixes.fix[m]) not in gp.heading_fixes or tv[n] - tv[m] > vp.max_fit_s:
                break
            k += 1
            std = max(std, self._std(m))
            nxt = m
            if k >= vp.max_fit_points or (k >= vp.fit_points and dist_n - float(np.interp(tv[m], odo.t_s, odo.dist_m)) >= max(
                    vp.min_baseline_m, math.sqrt(2.0) * std / noise)):
                break
        if k < vp.fit_points:
            return None
        return [m for m in range(nxt, n + 1) if self.usable[m]]

    def _heading_ekf(self, j: int, newest: int):
        """The Kalman fusion: the window (of some newer fix, up to ``newest``) whose middle epoch is j."""
        vp = self.params.validation
        for n in range(j + 1, newest + 1):
            idx = self._window_ekf(n)
            if idx is None or idx[len(idx) // 2] != j:
                continue
            fit, why = self._fit(idx)
            if fit is None:
                return None, why
            std = max(self._std(k) for k in idx)
            yaw_std = math.atan(math.sqrt(2.0) * std / fit.span_m)
            if yaw_std > math.radians(vp.max_heading_std_deg):
                return None, f"heading std {math.degrees(yaw_std):.1f} deg above validation.max_heading_std_deg"
            return (fit, idx, yaw_std), ""
        return None, "not the middle of any heading window"

    def _path(self, ob, pose_i, t_base: float, t_i: float, e0: float, n0: float, yaw0: float) -> tuple[list[float], list[float]]:
        """The interval-DR replay at every step between the base and the epoch (for drawing)."""
        o = self.odo
        k0, k1 = np.searchsorted(o.t_s, [t_base, t_i], side="right")
        c0, s0 = math.cos(yaw0 - ob[2]), math.sin(yaw0 - ob[2])
        pe: list[float] = []
        pn: list[float] = []
        for e_o, n_o in [(ob[0], ob[1])] + list(zip(o.east_m[k0:k1].tolist(), o.north_m[k0:k1].tolist())) + [(pose_i[0], pose_i[1])]:
            de, dn = e_o - ob[0], n_o - ob[1]
            pe.append(e0 + c0 * de - s0 * dn)
            pn.append(n0 + s0 * de + c0 * dn)
        return pe, pn

    def _fused_yaw(self, j: int, odo_yaw_at_fix: float) -> float:
        """The fused heading at fix j's time: the output yaw at the step that handled it, carried back by the odometry."""
        k = int(self.decision_step[j])
        if k < 0 or not math.isfinite(self.steps.yaw_rad[k]):
            return math.nan
        return float(self.steps.yaw_rad[k] - (self.odo.yaw_rad[k] - odo_yaw_at_fix))

    def replay(self, i: int) -> EpochReplay:
        vp, p = self.params.validation, self.params
        fx, tv = self.fixes, self.t_valid
        notes: list[str] = []
        engine_err, engine_trusted, engine_reason = self.engine_decision(i)
        std_i = self._std(i) if 0 <= i < len(tv) else math.nan
        base: int | None = None
        fit_idx: list[int] = []
        fit = None
        base_yaw_std = math.nan
        why_not: list[str] = []
        pose_i = self.odo.at(float(tv[i])) if self.usable[i] else None
        if pose_i is None:
            notes.append("this fix is outside the recorded steps or not finite: no interval DR")
        else:
            ekf = p.fusion.method == "ekf"
            max_age = max(3.0 * vp.lookback_s, vp.max_fit_s) if ekf else 3.0 * vp.lookback_s
            for j in range(i - 1, -1, -1):
                age = tv[i] - tv[j]
                if age > max_age:
                    break
                if age < vp.lookback_s or not self.usable[j]:
                    continue
                got, why = self._heading_ekf(j, i) if ekf else self._heading_paper(j, i)
                if got is not None:
                    (fit, fit_idx, base_yaw_std), base = got, j
                    break
                why_not.append(f"t {tv[j]:.2f}: {why}")
            if base is None:
                notes.append(f"no epoch {vp.lookback_s:g}..{max_age:g} s older with a usable {vp.fit_points}-point heading: not validated"
                             + (f" (newest candidate {why_not[0]})" if why_not else ""))
        path_e: list[float] = []
        path_n: list[float] = []
        fused_e: list[float] = []
        fused_n: list[float] = []
        err = thr = dist = err_gps = err_fused = yaw_fused = math.nan
        agrees = None
        if base is not None and fit is not None and pose_i is not None:
            # increments epoch to epoch (the engine's ring), replayed from the base fix along its fit heading
            poses = [self.odo.at(float(tv[k])) for k in range(base, i + 1) if self.usable[k]]
            incs = [relative_increment(a[0], a[1], a[2], b[0], b[1], b[2]) for a, b in zip(poses, poses[1:])]
            e0, n0, yaw0 = float(fx.east_m[base]), float(fx.north_m[base]), float(fit.course_rad)
            err_gps = interval_dr_error_m(e0, n0, yaw0, incs, float(fx.east_m[i]), float(fx.north_m[i]))
            err = err_gps
            ob = poses[0]
            path_e, path_n = self._path(ob, pose_i, float(tv[base]), float(tv[i]), e0, n0, yaw0)
            if p.fusion.method != "ekf" or vp.replay_fused_heading:
                # the paper fusion replays from the fused heading at the base too and keeps the worse error
                yaw_fused = self._fused_yaw(base, ob[2])
                if math.isfinite(yaw_fused):
                    err_fused = interval_dr_error_m(e0, n0, yaw_fused, incs, float(fx.east_m[i]), float(fx.north_m[i]))
                    err = max(err_gps, err_fused)
                    fused_e, fused_n = self._path(ob, pose_i, float(tv[base]), float(tv[i]), e0, n0, yaw_fused)
            dist = pose_i[3] - ob[3]
            thr = vp.max_error_m + vp.error_per_m * dist
            if p.fusion.method == "ekf":
                std_b = self._std(base)
                yaw_std = base_yaw_std if math.isfinite(base_yaw_std) else 0.0
                j = max(int(self.decision_step[i]), 0)
                off_std = float(self.steps.yaw_offset_std_rps[j]) if len(self.steps.t_s) else 0.0
                scale_std = float(self.steps.wheel_scale_std[j]) if len(self.steps.t_s) else 0.0
                off_std = off_std if math.isfinite(off_std) else 0.0
                scale_std = scale_std if math.isfinite(scale_std) else 0.0
                thr += vp.std_factor * math.hypot(std_i, std_b) + dist * (
                    math.tan(min(yaw_std, 1.0)) + scale_std + 0.5 * off_std * (float(tv[i]) - float(tv[base])))
            agrees = bool(err < thr)
        decision = _decision_text(engine_trusted, engine_reason, agrees)
        fe = tuple(float(fx.east_m[k]) for k in fit_idx)
        fn = tuple(float(fx.north_m[k]) for k in fit_idx)
        return EpochReplay(
            index=i, t_s=float(fx.t_s[i]), fix=int(fx.fix[i]), east_m=float(fx.east_m[i]), north_m=float(fx.north_m[i]), std_m=std_i,
            base_index=base, base_t_s=float(fx.t_s[base]) if base is not None else math.nan,
            fit_heading_rad=float(fit.course_rad) if fit is not None else math.nan, fit_speed_mps=float(fit.speed_mps) if fit is not None else math.nan,
            fit_points_east_m=fe, fit_points_north_m=fn, path_east_m=tuple(path_e), path_north_m=tuple(path_n),
            fused_heading_rad=float(yaw_fused), error_gps_heading_m=float(err_gps), error_fused_heading_m=float(err_fused),
            path_fused_east_m=tuple(fused_e), path_fused_north_m=tuple(fused_n),
            distance_m=float(dist), error_m=float(err), threshold_m=float(thr), agrees=agrees,
            engine_error_m=engine_err, engine_trusted=engine_trusted, engine_reason=engine_reason, decision=decision, notes=tuple(notes),
        )


def _decision_text(trusted: bool | None, reason: str, agrees: bool | None) -> str:
    if trusted is None:
        return "never handled by the engine (after the last speed step)"
    applied = "applied" if not reason else f"not applied: {reason}"
    trust = "GNSS trusted" if trusted else "GNSS not trusted"
    if agrees is None:
        return f"{trust}; {applied}"
    return f"{trust}; {applied}; replayed interval DR {'agrees' if agrees else 'disagrees'}"

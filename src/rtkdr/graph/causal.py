"""``fusion.method = graph``: the causal factor graph behind the engine's interface (``add`` / ``state()``).

:class:`GraphEngine` runs the core :class:`~rtkdr.core.Engine` (3.1-3.4: slope, DR, calibration learning,
the input monitor, 3.3's validation and the Kalman filter as the graph's front end) and, from its odometry
record and the fixes it was given, the fixed-lag graph (:mod:`rtkdr.graph.fixed_lag`). Every speed step's
output is the newest node propagated by the odometry since it (with the graph's offset and scale), so the
output latency stays one step; the graph updates at each node (``graph.node_spacing_s``, and at each fix).

Before the graph starts (:mod:`rtkdr.graph.start`: the DR so far laid onto the fixes so far fixes the
heading) the output is the core engine's. The graph needs no GPS heading, so it starts on 16 m
single-point fixes where the Kalman filter waits for one.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from rtkdr.core.dr import dr_step
from rtkdr.core.fusion import correction_speed_mps, correction_step
from rtkdr.core.types import Calibration, GnssPosition, Mode, Status, StepOutput
from rtkdr.graph.fixed_lag import Fix, FixedLagGraph
from rtkdr.graph.fixes import SQRT2
from rtkdr.graph.start import start_pose

START_BUFFER_S = 120.0  # the stretch the start is fitted on: at most this long (DR drift over it stays small)
VERDICT_WAIT_STEPS = 3  # speed steps a fix waits for the front end's verdict before it is used without one


class GraphEngine:
    """The engine interface (``add``, ``state``, ``calibration``, ...) with the causal graph's pose.

    engine_cls: the core Engine class to run inside (:func:`rtkdr.compiled.select_engine`'s)."""

    def __init__(self, params, calibration: Calibration | None = None, engine_cls=None):
        if engine_cls is None:
            from rtkdr.core import Engine as engine_cls
        self.params = p = params
        self.inner = engine_cls(p, calibration, record_odometry=True)
        self.rejections = self.inner.rejections
        cal0 = self.inner.calibration()
        self._cal0 = cal0
        self._rows = self.inner.odometry_record()  # the engine's own list: read from _n_rows on
        self._verdicts = self.inner.fix_verdicts()
        self._n_rows = self._n_verdicts = 0
        self._verdict: dict[float, tuple[bool, float]] = {}  # receiver stamp -> (refused, std^2 inflation)
        self._pending: deque[tuple[GnssPosition, int]] = deque()  # fix, rows seen when it came
        self._pos_fixes = frozenset(p.gnss.position_fixes)
        self._calibrated = calibration is not None
        self.graph = FixedLagGraph(p, cal0, self._calibrated, p.gnss.latency_s + cal0.gnss_latency_s)
        self.restarts = 0  # the graph's solve failed (GTSAM: an indeterminate system) and it started again
        self.started = False
        # before the start: the DR from the first step (DR frame) and the fixes with the DR at their time
        self._dr = (0.0, 0.0, 0.0)
        self._dr_rows: deque[tuple[float, float, float, float]] = deque()  # t_s, east, north, yaw (DR frame)
        # t_valid, DR antenna east/north, fix east/north, per-axis std, step time
        self._start_fixes: deque[tuple[float, float, float, float, float, float, float]] = deque()
        # after it: the open segment (steps since the newest node) and the pose propagated along it
        self._open: list[tuple] = []
        self._open_pose: list[tuple[float, float, float]] = []
        self._pose = (math.nan, math.nan, math.nan)
        self._dist_since_node = 0.0
        self._corr = (0.0, 0.0)  # east_m, north_m: the output is the graph's pose minus this, converging to 0
        self._t_fix_used = -math.inf
        self._late: list = []  # fixes for nodes already in the window, added at the next update
        self._speed_at: dict[int, float] = {}  # the wheels' speed at the window's nodes
        self.held_at_rest = 0  # fixes not used: the car stood still

    # ------------------------------------------------------------------ the engine's interface
    def add(self, sample) -> StepOutput | None:
        out = self.inner.add(sample)
        if type(sample) is GnssPosition and sample.fix in self._pos_fixes:
            self._pending.append((sample, self._n_rows))
        if len(self._verdicts) > self._n_verdicts:
            for t, refused, inflation in self._verdicts[self._n_verdicts:]:
                self._verdict[t] = (refused > 0.5, inflation)
            self._n_verdicts = len(self._verdicts)
        if len(self._rows) > self._n_rows:
            self._steps(out)
        if out is None:
            return None
        return self._output(out)

    def add_gnss(self, g: GnssPosition) -> None:
        self.add(g)

    def state(self) -> StepOutput:
        return self._output(self.inner.state())

    def calibration(self) -> Calibration:
        inner = self.inner.calibration()
        if not self.started:
            return inner
        g = self.graph
        return Calibration(yaw_offset_rps=g.bias[0], mount_pitch_rad=inner.mount_pitch_rad, wheel_scale=g.bias[1],
                           gnss_latency_s=inner.gnss_latency_s, learned=True)

    def calibration_notes(self) -> list[str]:
        notes = list(self.inner.calibration_notes())
        g = self.graph
        if not self.started and not self.restarts:
            notes.append("the causal factor graph never started: the fixes never fixed the heading "
                         f"to graph.start_heading_std_deg = {self.params.graph.start_heading_std_deg:g}; "
                         "the track is the Kalman filter's")
        else:
            notes.append(("" if self.started else "the track's end is the Kalman filter's (the graph did not start again): ")
                         + f"causal factor graph (GTSAM iSAM2, {self.params.graph.lag_s:g} s window): {g.n} nodes, "
                         f"{g.used} fixes ({g.refused_used} refused by the front end and its own gate, "
                         f"{g.dropped} too late for the window, {self.held_at_rest} at rest: position held)"
                         + (f"; restarted {self.restarts} x (GTSAM: an indeterminate window)" if self.restarts else ""))
        return notes

    def calibration_settled(self) -> bool:
        return self.inner.calibration_settled()

    def odometry_record(self):
        return self.inner.odometry_record()

    def fix_verdicts(self):
        return self.inner.fix_verdicts()

    @property
    def imu_seen(self) -> bool:
        return self.inner.imu_seen

    # ------------------------------------------------------------------ steps and fixes
    def _latency_s(self, out: StepOutput | None) -> float:
        """The engine's GNSS latency (configured + its clock regression's): the graph takes it, not a state of its
        own (in positions alone the latency trades with an along-track offset: v x 0.1 s is 3 m at 30 m/s)."""
        if out is not None and math.isfinite(out.gnss_latency_s):
            return out.gnss_latency_s
        return self.params.gnss.latency_s + self._cal0.gnss_latency_s

    def _steps(self, out: StepOutput | None) -> None:
        rows = self._rows[self._n_rows:]
        self._n_rows = len(self._rows)
        if not self.started:
            for r in rows:
                self._dr_step(r)
        else:
            for r in rows:
                self._propagate(r)
        self._take_fixes(out)
        if not self.started:
            self._try_start()
        elif self._open and self._open[-1][0] - self.graph.t_node[-1] >= self.params.graph.node_spacing_s:
            self._close(len(self._open) - 1, [])

    def _dr_step(self, r: tuple) -> None:
        t, _, dist, yaw_int, turn, _ = r
        o, s = self._cal0.yaw_offset_rps, self._cal0.wheel_scale
        e, n, y = self._dr
        self._dr = dr_step(e, n, y, s * dist, yaw_int - o * turn if turn > 0 else 0.0)
        self._dr_rows.append((t, *self._dr))
        while self._dr_rows and self._dr_rows[0][0] < t - START_BUFFER_S:
            self._dr_rows.popleft()
        while self._start_fixes and self._start_fixes[0][0] < t - START_BUFFER_S:
            self._start_fixes.popleft()

    def _propagate(self, r: tuple, blend: bool = True) -> None:
        """One step of the newest node's pose by the odometry; blend: the output's correction converges (3.5.2)."""
        t, dt, dist, yaw_int, turn, _ = r
        o, s = self.graph.bias
        e, n, y = self._pose
        self._pose = dr_step(e, n, y, s * dist, yaw_int - o * turn if turn > 0 else 0.0)
        self._dist_since_node += abs(s * dist)
        self._open.append(r)
        self._open_pose.append(self._pose)
        ce, cn = self._corr
        if blend and (ce or cn):
            fp = self.params.fusion
            v = correction_speed_mps(math.hypot(ce, cn), fp.blend_time_s, fp.min_correction_mps, self.params.ekf.max_correction_mps)
            de, dn = correction_step(ce, cn, v, dt, fp.max_correction_step_m)
            self._corr = (ce - de, cn - dn)

    def _take_fixes(self, out: StepOutput | None) -> None:
        """The fixes whose front-end verdict is in (or that waited VERDICT_WAIT_STEPS for one)."""
        waiting_init = out is not None and out.mode == Mode.INIT
        lat = self._latency_s(out)
        self.graph.latency_s = lat
        while self._pending:
            g, seen = self._pending[0]
            verdict = self._verdict.pop(g.t_s, None)
            if verdict is None and not waiting_init and self._n_rows - seen < VERDICT_WAIT_STEPS:
                break
            self._pending.popleft()
            if not (math.isfinite(g.east_m) and math.isfinite(g.north_m)):
                continue
            if out is not None and out.standstill:  # 3.5.2: at rest the position is held (a lie held at a stop
                self.held_at_rest += 1              # has nothing to be checked against: no motion, no DR shape)
                continue
            refused, inflation = verdict if verdict is not None else (False, 1.0)
            self._fix(g, refused, inflation, g.t_s - lat)

    def _fix_record(self, g: GnssPosition, refused: bool, inflation: float, t_valid: float) -> Fix:
        """The fix with its per-axis std: the receiver's (h_std is the hypot of the axes, docs/drive_format.md)
        or the fix type's default, inflated as the front end's Kalman filter found its class's spread."""
        p = self.params
        std = g.h_std_m if math.isfinite(g.h_std_m) and g.h_std_m > 0 else p.gnss.default_std_m(g.fix)
        axis = max(std / SQRT2, p.gnss.min_std_m) * math.sqrt(max(inflation, 1.0))
        share, tau = p.graph.budget(g.fix)
        return Fix(t_s=g.t_s, t_valid_s=t_valid, east_m=g.east_m, north_m=g.north_m, fix=int(g.fix), white_std_m=axis * math.sqrt(1.0 - share),
                   bias_std_m=axis * math.sqrt(share), bias_tau_s=tau, refused=refused)

    def _fix(self, g: GnssPosition, refused: bool, inflation: float, t_valid: float) -> None:
        f = self._fix_record(g, refused, inflation, t_valid)
        if not self.started:
            # every fix, refused or not: the filter's verdicts do not hold before the graph's start (after a
            # restart it may refuse for ever); the fit's variance factor widens the start for what disagrees
            if not self._dr_rows or t_valid < self._dr_rows[0][0]:
                return
            times = [r[0] for r in self._dr_rows]
            k = min(int(np.searchsorted(times, t_valid)), len(times) - 1)
            _, e, n, y = self._dr_rows[k]
            lx, ly = self.params.gnss.lever_arm_x_m, self.params.gnss.lever_arm_y_m
            c, s = math.cos(y), math.sin(y)
            self._start_fixes.append((t_valid, e + c * lx - s * ly, n + s * lx + c * ly, g.east_m, g.north_m,
                                      math.hypot(f.white_std_m, f.bias_std_m), times[k]))
            return
        graph = self.graph
        if self._open and t_valid > graph.t_node[-1]:  # inside the open segment: a node at its step
            times = [r[0] for r in self._open]
            k = min(int(np.searchsorted(times, t_valid)), len(times) - 1)
            self._close(k, [f])
            return
        node = graph.node_for(t_valid)
        if node < 0:
            graph.dropped += 1
            return
        est = graph.estimate
        h = est.h_std_m if est is not None else 0.0
        pose = graph.smoother.calculateEstimatePose2(graph.x(node))
        self._late.append((node, f, graph.t_node[node], self._speed_at.get(node, 0.0), (pose.x(), pose.y(), pose.theta()), h))

    def _close(self, k: int, fixes: list[Fix]) -> None:
        """A node at open step k (rows 0..k), with fixes at it; rows after k stay open, re-propagated."""
        graph = self.graph
        rows, rest = self._open[:k + 1], self._open[k + 1:]
        t_node = rows[-1][0]
        guess = self._open_pose[k]
        speed = self._speed(rows)
        est = graph.estimate
        h = est.h_std_m if est is not None else 0.0
        at = [(f, t_node, speed, guess, h) for f in fixes]
        try:
            graph.add_node(t_node, rows, guess, at, self._late)
        except RuntimeError:  # GTSAM found the window indeterminate: start again from here (never stuck)
            self._restart()
            return
        self._speed_at = {**{m: v for m, v in self._speed_at.items() if m >= graph.n - 64}, graph.n - 1: speed}
        if fixes or self._late:
            self._t_fix_used = max(self._t_fix_used, max([t_node] + [x[2] for x in self._late]))
        self._late = []
        old_e, old_n, _ = self._pose
        est = graph.estimate
        self._pose = (est.east_m, est.north_m, est.yaw_rad)
        self._dist_since_node = 0.0
        self._open, self._open_pose = [], []
        for r in rest:
            self._propagate(r, blend=False)  # shown already: their share of the blend is done
        # the output does not jump to the new estimate: it converges to it as the Kalman filter's does (3.5.2)
        ce, cn = self._corr
        self._corr = (ce + self._pose[0] - old_e, cn + self._pose[1] - old_n)

    def _restart(self) -> None:
        """A new graph, started again from the DR laid onto the next fixes (the output is the Kalman filter's
        until then), with the calibration the failed one had reached."""
        old = self.graph
        cal = Calibration(yaw_offset_rps=old.bias[0], mount_pitch_rad=self._cal0.mount_pitch_rad, wheel_scale=old.bias[1],
                          gnss_latency_s=old.latency_s - self.params.gnss.latency_s, learned=True)
        self._cal0 = cal
        self.graph = FixedLagGraph(self.params, cal, self._calibrated, old.latency_s)
        self.graph.used, self.graph.refused_used, self.graph.dropped = old.used, old.refused_used, old.dropped
        self.started = False
        self.restarts += 1
        self._dr = (0.0, 0.0, 0.0)
        self._open, self._open_pose, self._late = [], [], []
        self._speed_at = {}

    def _speed(self, rows: list[tuple]) -> float:
        """The wheels' speed [m/s] over the last steps of a segment (the graph's wheel scale applied)."""
        dt = sum(r[1] for r in rows[-5:])
        return self.graph.bias[1] * sum(r[2] for r in rows[-5:]) / dt if dt > 0 else 0.0

    def _try_start(self) -> None:
        if len(self._start_fixes) < 3 or not self._dr_rows:
            return
        fx = np.array(self._start_fixes)
        s = start_pose(fx[:, 1:3], fx[:, 3:5], fx[:, 5], self._dr_rows[-1][1:],
                       math.radians(self.params.graph.start_heading_std_deg))
        if s is None:
            return
        t_now = self._dr_rows[-1][0]
        self.graph.start(t_now, s.pose, s.sigmas)
        self.started = True
        self._corr = (0.0, 0.0)
        est = self.graph.estimate
        self._pose = (est.east_m, est.north_m, est.yaw_rad)
        self._t_fix_used = float(fx[-1, 6])
        self._dr_rows.clear()
        self._start_fixes.clear()

    # ------------------------------------------------------------------ output
    def _output(self, out: StepOutput) -> StepOutput:
        if not self.started:
            return out
        est = self.graph.estimate
        p = self.params
        d = self._dist_since_node
        h = math.sqrt(est.h_std_m ** 2 + p.ekf.pos_noise_m2_per_m * d + (d * est.heading_std_rad) ** 2)
        mode = Mode.GNSS if out.t_s - self._t_fix_used <= p.gnss.timeout_s else Mode.DR
        status = Status.FUSED if out.mode == Mode.INIT else out.status
        e, n, y = self._pose
        ce, cn = self._corr
        corr = math.hypot(ce, cn)
        res_w = self.graph.fix_results.get(out.fix_t_s, (math.nan, math.nan))
        return out._replace(east_m=e - ce, north_m=n - cn, yaw_rad=(y + math.pi) % (2 * math.pi) - math.pi,
                            h_std_m=math.hypot(h, corr), heading_std_rad=est.heading_std_rad,
                            yaw_offset_rps=est.yaw_offset_rps, wheel_scale=est.wheel_scale, gnss_latency_s=est.latency_s,
                            correction_m=corr, mode=mode, status=status, graph_residual_sigma=res_w[0],
                            graph_weight=res_w[1])

"""The robustness benchmark (issue 11, point 9): the estimator on every receiver and road the users have.

A matrix of cells (scenario x GNSS profile x vehicle profile, optionally a
GNSS rate) x seeds. Each run: simulate (``rtkdr.sim``), run the estimator
(``rtkdr.replay``, as ``rtkdr bench accuracy`` does), evaluate the fused track
and the GNSS-only baseline built from the drive's own fixes with the same
evaluator as ``rtkdr eval`` (``rtkdr.eval``), and score the criteria of
:mod:`rtkdr.bench.criteria`. A cell passes when every seed passes every
criterion; the table shows the worst seed per criterion and the 90th
percentile over the seeds (:mod:`rtkdr.bench.robustness_report`). The
criteria (v2, issue 25 point 6) and their reasons: docs/benchmarks.md.
"""

from __future__ import annotations

import fnmatch
import math
import re
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from rtkdr.bench import criteria as C
from rtkdr.bench.criteria import Criterion, LateralRule, Score, score
from rtkdr.eval.metrics import DriftStats

SEEDS: tuple[int, ...] = tuple(range(10))  # the figures the README states: 10 seeds, the worst decides
INIT_MODE = "init"  # the track's mode while the engine initialises (rtkdr.io.track)
PERCENTILE = 90.0  # the table's second figure per criterion: this percentile over the seeds (nearest rank)
_SEED_RANGE = re.compile(r"^\s*(\d+)\s*(?:-\s*(\d+)\s*)?$")


class SeedRangeError(ValueError):
    """A ``--seeds`` value that is not ``A`` or ``A-B`` with A <= B."""


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"3"`` -> (3,); ``"0-9"`` -> (0, ..., 9); comma-separated parts are joined (``"0-2,7"``), sorted, unique."""
    out: set[int] = set()
    for part in text.split(","):
        m = _SEED_RANGE.match(part)
        if not m:
            raise SeedRangeError(f"seeds {text!r}: expected A or A-B (e.g. 0-9), got {part.strip()!r}")
        a, b = int(m.group(1)), int(m.group(2) if m.group(2) is not None else m.group(1))
        if b < a:
            raise SeedRangeError(f"seeds {text!r}: the range {a}-{b} is empty (A must not exceed B)")
        out.update(range(a, b + 1))
    return tuple(sorted(out))


@dataclass(frozen=True)
class Cell:
    """One combination a real user has. ``overrides``: simulator ``--set`` pairs (e.g. a GNSS rate)."""

    scenario: str
    gnss_profile: str = "rtk-10hz"
    vehicle_profile: str = "can-50hz"
    overrides: tuple[tuple[str, float], ...] = ()

    @property
    def name(self) -> str:
        rate = dict(self.overrides).get("gnss.rate_hz")
        gnss = self.gnss_profile + (f"@{rate:g}Hz" if rate is not None else "")
        extra = [f"{k}={v:g}" for k, v in self.overrides if k != "gnss.rate_hz"]
        return "/".join([self.scenario, gnss, self.vehicle_profile, *extra])

    @property
    def lateral_rule(self) -> LateralRule:
        """The lateral criteria of the cell's receiver class (:data:`rtkdr.bench.criteria.LATERAL_RULES`)."""
        return C.lateral_rule(self.gnss_profile)


def make_cell(scenario: str, gnss: str = "rtk-10hz", vehicle: str = "can-50hz", rate_hz: float | None = None) -> Cell:
    """A :class:`Cell`; ``rate_hz`` overrides the GNSS profile's rate (``gnss.rate_hz``)."""
    overrides = (("gnss.rate_hz", float(rate_hz)),) if rate_hz is not None else ()
    return Cell(scenario=scenario, gnss_profile=gnss, vehicle_profile=vehicle, overrides=overrides)


MATRIX: tuple[Cell, ...] = (
    # open road: the paper's world, then the receivers most cars have
    make_cell("open-highway"),
    make_cell("open-highway", "dgps-1hz", "can-5hz-noimu"),
    make_cell("open-highway", "dgps-1hz", "can-50hz", rate_hz=0.5),
    make_cell("open-highway", "single-5hz", "can-50hz"),
    make_cell("open-highway", "rtk-5hz-float", "ticks-100hz"),
    make_cell("open-highway", "rtk-10hz", "big-offsets"),
    # city
    make_cell("urban-canyon"),
    make_cell("urban-canyon", "single-5hz", "can-5hz-noimu"),
    make_cell("urban-canyon", "dgps-1hz", "can-50hz"),
    make_cell("urban-canyon", "dgps-1hz", "ticks-100hz", rate_hz=2.0),
    make_cell("urban-canyon", "lying-multipath", "can-50hz"),
    make_cell("deep-urban", "lying-multipath", "can-50hz"),
    make_cell("deep-urban", "single-5hz", "can-5hz-noimu"),
    make_cell("deep-urban", "dgps-1hz", "can-50hz"),
    make_cell("deep-urban", "rtk-5hz-float", "big-offsets"),
    # tunnels
    make_cell("tunnel-1km"),
    make_cell("tunnel-1km", "dgps-1hz", "can-5hz-noimu"),
    make_cell("tunnel-2km", "rtk-5hz-float", "can-50hz"),
    make_cell("tunnel-2km", "dgps-1hz", "can-5hz-noimu"),
    make_cell("tunnel-2km", "single-5hz", "ticks-100hz"),
    # grades, large sensor errors, low speed
    make_cell("hills", "rtk-10hz", "big-offsets"),
    make_cell("hills", "dgps-1hz", "big-offsets"),
    make_cell("hills", "rtk-5hz-float", "can-5hz-noimu"),
    make_cell("parking", "rtk-10hz", "ticks-100hz"),
    make_cell("parking", "dgps-1hz", "can-5hz-noimu"),
)


class CellSelectionError(ValueError):
    """A ``--cell`` pattern that matches no cell of the matrix."""


def select_cells(patterns: list[str] | None, matrix: tuple[Cell, ...] | None = None) -> tuple[Cell, ...]:
    """Cells of ``matrix`` (default :data:`MATRIX`) whose name matches any of ``patterns`` (exact or shell glob:
    ``'deep-urban/*'``); all if none."""
    matrix = MATRIX if matrix is None else matrix
    if not patterns:
        return matrix
    unmatched = [p for p in patterns if not any(fnmatch.fnmatchcase(c.name, p) for c in matrix)]
    if unmatched:
        raise CellSelectionError(f"no cell matches {', '.join(unmatched)} (cells: {', '.join(c.name for c in matrix)})")
    return tuple(c for c in matrix if any(fnmatch.fnmatchcase(c.name, p) for p in patterns))


@dataclass(frozen=True)
class RunSeries:
    """What one run's scoring needs, on the reference's epochs (arrays of shape (n,), metres, absolute s).

    ``fused_*`` / ``gnss_*``: errors of the fused track and of the GNSS-only
    baseline (nan where that track has no position); ``track_t_s`` and
    ``track_initialised``: the fused track's rows (shape (m,)) and whether
    each is past initialisation (mode not ``init``); ``fix_t_s``: times of
    the usable fixes (fix != none); ``gnss_h_p95_m``: the baseline's
    horizontal p95; ``drift``: the evaluator's tunnel/outage segments of the
    fused track; ``within_3sigma``: the evaluator's figure for the fused
    track; ``max_step_excess_m``: the evaluator's largest step beyond the
    distance driven from initialisation on (while initialising the engine
    passes the receiver's fixes through, and their jitter is the receiver's),
    ``max_step_excess_all_m`` the same over the whole track; ``fused_h_std_m``
    the fused track's h_std on the reference epochs (nan: none);
    ``drift_oracle_m`` per ``drift`` segment the oracle drift [m]
    (:mod:`rtkdr.bench.oracle`; nan or missing: the 1 % bound alone).
    """

    t_s: np.ndarray
    ref_speed_mps: np.ndarray
    fused_lat_m: np.ndarray
    fused_h_m: np.ndarray
    gnss_lat_m: np.ndarray
    gnss_h_m: np.ndarray
    track_t_s: np.ndarray
    track_initialised: np.ndarray
    fix_t_s: np.ndarray
    gnss_h_p95_m: float
    drift: tuple[DriftStats, ...]
    max_step_excess_m: float
    within_3sigma: float
    max_step_excess_all_m: float = math.nan
    fused_h_std_m: np.ndarray | None = None
    drift_oracle_m: tuple[float, ...] = ()


@dataclass(frozen=True)
class RunRecord:
    """One cell x seed: every criterion's score, the figures behind them, and any error the run raised."""

    cell: str
    seed: int
    scores: tuple[Score, ...]
    fused_lat_mean_m: float = math.nan
    gnss_lat_mean_m: float = math.nan
    fused_lat_tail_m: float = math.nan  # the rule's tail statistic (p95 or max), nan when the rule has none
    gnss_lat_tail_m: float = math.nan
    fused_h_max_m: float = math.nan
    gnss_h_p95_m: float = math.nan
    n_gnss_returns: int = 0
    wall_s: float = 0.0
    error: str = ""

    @property
    def passed(self) -> bool:
        return not self.error and all(s.passed for s in self.scores)


@dataclass(frozen=True)
class CellResult:
    """All seeds of one cell; ``worst``: per criterion the seed furthest from (or past) its limit (it decides PASS);
    ``p90``: per criterion the seed at the 90th percentile of that distance (nearest rank, applicable seeds)."""

    cell: Cell
    runs: tuple[RunRecord, ...]
    worst: tuple[tuple[int, Score], ...] = field(default=())
    p90: tuple[tuple[int, Score], ...] = field(default=())

    @property
    def passed(self) -> bool:
        return bool(self.runs) and all(r.passed for r in self.runs)


def _drift_score(s: RunSeries, t0: float) -> Score:
    """The worst tunnel/outage (largest growth over its own limit) of the segments >= DRIFT_MIN_LENGTH_M."""
    worst = None
    for k, d in enumerate(s.drift):
        if d.length_m < C.DRIFT_MIN_LENGTH_M:
            continue
        growth = C.drift_growth_pct(d.max_error_m, C.entry_error_m(s.t_s, s.fused_h_m, d.t_start_s), d.length_m)
        oracle = s.drift_oracle_m[k] if k < len(s.drift_oracle_m) else math.nan
        limit = C.drift_limit_pct(d.length_m, oracle)
        m = growth / limit if not math.isnan(growth) else math.inf
        if worst is None or m > worst[0]:
            worst = (m, growth, limit, d, oracle)
    if worst is None:
        return score(Criterion.DRIFT, math.nan, C.DRIFT_PCT_MAX, applicable=False)
    _, growth, limit, d, oracle = worst
    return score(Criterion.DRIFT, growth, limit, detail=f"{d.label} at {d.t_start_s - t0:.0f} s, {d.length_m:.0f} m, "
                 f"growth {growth * d.length_m / 100:.2f} m, oracle {oracle:.2f} m")


def score_series(s: RunSeries, rule: LateralRule) -> tuple[tuple[Score, ...], dict[str, float]]:
    """Every criterion on one run (``rule``: the receiver class's lateral criteria), and the figures behind them."""
    t_usable = C.first_usable_motion_s(s.t_s, s.ref_speed_mps, s.fix_t_s)
    delay = C.init_delay_s(s.track_t_s, s.track_initialised, t_usable)
    cover = C.coverage_from(s.t_s, s.fused_h_m, t_usable + C.INIT_WITHIN_S)
    fused_mean, gnss_mean = C.lateral_means_m(s.fused_lat_m, s.gnss_lat_m)
    recent = C.recent_gnss(s.t_s, s.fix_t_s)
    h_max = C.max_error_where(s.fused_h_m, recent)
    limit = C.divergence_limit_m(s.gnss_h_p95_m)
    fused_tail, gnss_tail = C.lateral_tails_m(s.fused_lat_m, s.gnss_lat_m, rule.tail) if rule.tail else (math.nan, math.nan)
    h_std = s.fused_h_std_m if s.fused_h_std_m is not None else np.full(len(s.t_s), math.nan)
    returns = C.gnss_return_times_s(s.fix_t_s)
    rec = [(t, C.recovery_ratio(s.t_s, s.fused_h_m, s.gnss_h_m, t)) for t in returns]
    rec = [(t, r) for t, r in rec if not math.isnan(r)]
    worst_rec = max(rec, key=lambda x: x[1], default=None)
    t0 = s.t_s[0] if len(s.t_s) else 0.0
    scores = (
        score(Criterion.COVERAGE, cover, C.COVERAGE_MIN),
        score(Criterion.INIT, delay, C.INIT_WITHIN_S),
        score(Criterion.LATERAL, fused_mean, rule.mean_limit_m(gnss_mean),
              detail=f"fused mean {fused_mean:.3f} m vs GNSS-only {gnss_mean:.3f} m ({rule.receiver}: "
                     f"<= {rule.factor:g} x GNSS-only + {rule.offset_m:g} m)"),
        score(Criterion.LATERAL_TAIL, fused_tail, rule.tail_limit_m(gnss_tail), applicable=rule.tail is not None,
              detail=f"fused {rule.tail} {fused_tail:.3f} m vs GNSS-only {gnss_tail:.3f} m" if rule.tail else ""),
        score(Criterion.DIVERGENCE, h_max, limit, detail=f"at {C.time_of_max_s(s.t_s, s.fused_h_m, recent) - t0:.0f} s; "
              f"limit max({C.DIVERGENCE_FLOOR_M:g}, 3 x p95 {s.gnss_h_p95_m:.2f}) m"),
        _drift_score(s, t0),
        score(Criterion.RECOVERY, worst_rec[1] if worst_rec else math.nan, C.RECOVERY_FACTOR, applicable=worst_rec is not None,
              detail=f"GNSS back at {worst_rec[0] - t0:.0f} s" if worst_rec else ""),
        score(Criterion.STEPS, s.max_step_excess_m, C.STEP_EXCESS_MAX_M,
              detail=f"{s.max_step_excess_all_m:.2f} m including the fixes passed through while initialising"),
        score(Criterion.SIGMA, s.within_3sigma, C.WITHIN_3SIGMA_MIN),
        score(Criterion.SIGMA_USEFUL, C.sigma_usefulness(s.fused_h_m, h_std), C.SIGMA_USEFUL_MAX,
              applicable=s.fused_h_std_m is not None, detail="median h_std / median horizontal error"),
    )
    figures = {"fused_lat_mean_m": fused_mean, "gnss_lat_mean_m": gnss_mean, "fused_lat_tail_m": fused_tail,
               "gnss_lat_tail_m": gnss_tail, "fused_h_max_m": h_max,
               "gnss_h_p95_m": s.gnss_h_p95_m, "n_gnss_returns": len(returns)}
    return scores, figures


def failed_scores(message: str) -> tuple[Score, ...]:
    """Every criterion failed with ``message`` (a run that raised: nothing was measured)."""
    return tuple(Score(criterion=c, value=math.nan, limit=math.nan, passed=False, applicable=True, detail=message)
                 for c in Criterion)


def series_of_run(drive, track, sim=None) -> tuple[RunSeries, object]:
    """The fused track and the drive's own fixes through the evaluator: (series for scoring, Evaluation).

    ``sim``: the :class:`rtkdr.sim.SimDrive` the drive was written from, for the oracle drift of each
    tunnel/outage (None: the drift criterion's 1 % bound alone)."""
    from rtkdr.core.types import Fix
    from rtkdr.eval import evaluate_drive
    from rtkdr.eval.drive_eval import evaluation_plane, rtk_only_track
    from rtkdr.eval.metrics import error_series, evaluate_track
    from rtkdr.io.track import Track

    ev = evaluate_drive(track, drive)
    plane = evaluation_plane(drive)
    ref = drive.reference
    fused = error_series(track, ref, plane)
    gnss = error_series(rtk_only_track(drive), ref, plane)
    initialised = np.asarray(track.mode != INIT_MODE, bool)
    step_excess = ev.fused.max_step_excess_m
    if initialised.any():
        k = int(np.argmax(initialised))
        after_init = Track.minimal(track.t_s[k:], track.lat_deg[k:], track.lon_deg[k:], h_std_m=track.h_std_m[k:],
                                   mode=track.mode[k:])
        step_excess = evaluate_track("after init", after_init, ref, [], plane).max_step_excess_m
    oracle: tuple[float, ...] = ()
    if sim is not None:
        from rtkdr.bench.oracle import segment_oracle_drift_m

        oracle = tuple(segment_oracle_drift_m(sim, d.t_start_s, d.t_end_s) for d in ev.fused.drift)
    series = RunSeries(
        t_s=np.asarray(ref.t_s, float), ref_speed_mps=np.asarray(ref.speed_mps, float),
        fused_lat_m=fused.lateral_m, fused_h_m=fused.horizontal_m, gnss_lat_m=gnss.lateral_m, gnss_h_m=gnss.horizontal_m,
        track_t_s=np.asarray(track.t_s, float), track_initialised=initialised,
        fix_t_s=np.array([g.t_s for g in drive.gnss if g.fix != Fix.NONE], float),
        gnss_h_p95_m=ev.rtk_only.horizontal.p95_m, drift=tuple(ev.fused.drift),
        max_step_excess_m=step_excess, within_3sigma=ev.fused.within_3sigma, max_step_excess_all_m=ev.fused.max_step_excess_m,
        fused_h_std_m=fused.h_std_m, drift_oracle_m=oracle,
    )
    return series, ev


def run_one(cell: Cell, seed: int, params_overrides: dict | None = None, smooth: bool = False) -> RunRecord:
    """Simulate, run and score one cell with one seed (a module-level function: it runs in worker processes).
    smooth: the offline track (``rtkdr run --smooth``: the factor graph, or the RTS pass by graph.smoother)."""
    from rtkdr.io.drive import load_drive
    from rtkdr.replay import params_for_drive, run_drive
    from rtkdr.sim import simulate, write_drive

    t0 = time.perf_counter()
    try:
        sim = simulate(cell.scenario, seed=seed, overrides=dict(cell.overrides) or None,
                       gnss_profile=cell.gnss_profile, vehicle_profile=cell.vehicle_profile)
        with tempfile.TemporaryDirectory(prefix="rtkdr-robust-") as tmp:
            folder = write_drive(sim, Path(tmp) / "drive")
            drive = load_drive(folder)
            result = run_drive(drive, params_for_drive(drive, None, params_overrides), smooth=smooth)
            series, _ = series_of_run(drive, result.track, sim)
    except Exception as exc:  # recorded and shown as FAIL with its message: one broken cell must not hide the rest
        message = f"{type(exc).__name__}: {exc}"
        return RunRecord(cell=cell.name, seed=seed, scores=failed_scores(message), wall_s=time.perf_counter() - t0, error=message)
    scores, fig = score_series(series, cell.lateral_rule)
    return RunRecord(cell=cell.name, seed=seed, scores=scores, wall_s=time.perf_counter() - t0, **fig)


def _badness(c: tuple[int, Score]) -> tuple[bool, float]:
    return (not c[1].passed, C.margin(c[1]))


def _candidates(runs: tuple[RunRecord, ...], k: int, crit: Criterion) -> list[tuple[int, Score]]:
    cands = [(r.seed, r.scores[k]) for r in runs]
    if any(s.criterion != crit for _, s in cands):
        raise ValueError(f"scores out of criterion order in {runs[0].cell}")
    return cands


def worst_per_criterion(runs: tuple[RunRecord, ...]) -> tuple[tuple[int, Score], ...]:
    """Per criterion (table order) the (seed, score): failing first, then the largest :func:`~rtkdr.bench.criteria.margin`."""
    out = []
    for k, crit in enumerate(Criterion):
        cands = _candidates(runs, k, crit)
        if cands:  # max() keeps the first of equal keys: the lowest seed
            out.append(max(cands, key=_badness))
    return tuple(out)


def percentile_per_criterion(runs: tuple[RunRecord, ...], pct: float = PERCENTILE) -> tuple[tuple[int, Score], ...]:
    """Per criterion the (seed, score) at the ``pct`` percentile of the seeds ordered as :func:`worst_per_criterion`
    orders them (best first), nearest rank, over the seeds where it applies (else the worst, which shows '-').

    By the distance to the limit, not the raw value: the lateral, drift and divergence limits differ per seed
    (the GNSS-only figures and the oracle do). Where the limit is fixed it is the value's own percentile.
    """
    out = []
    for k, crit in enumerate(Criterion):
        cands = _candidates(runs, k, crit)
        judged = sorted((c for c in cands if c[1].applicable), key=_badness)  # stable: lower seed first among equals
        if judged:
            out.append(judged[max(0, math.ceil(pct / 100.0 * len(judged)) - 1)])
        elif cands:
            out.append(cands[0])
    return tuple(out)


def collect(cells: tuple[Cell, ...], records: list[RunRecord]) -> list[CellResult]:
    """Group records by cell, in matrix order and seed order (so the result is the same however it was run)."""
    out = []
    for cell in cells:
        runs = tuple(sorted((r for r in records if r.cell == cell.name), key=lambda r: r.seed))
        out.append(CellResult(cell=cell, runs=runs, worst=worst_per_criterion(runs), p90=percentile_per_criterion(runs)))
    return out


def run_matrix(cells: tuple[Cell, ...] | None = None, seeds: tuple[int, ...] = SEEDS, jobs: int = 1,
               params_overrides: dict | None = None, progress: Callable[[RunRecord], None] | None = None,
               runner: Callable[[Cell, int, dict | None], RunRecord] | None = None) -> list[CellResult]:
    """Every cell (default :data:`MATRIX`) x seed, in ``jobs`` processes (1: in this process).

    ``progress`` is called after each run; ``runner`` (default :func:`run_one`) must be picklable for jobs > 1.
    """
    from rtkdr.core import Params

    cells = MATRIX if cells is None else cells
    runner = run_one if runner is None else runner
    Params().with_overrides(params_overrides or {})  # a bad --set key fails now, not in 75 workers
    tasks = [(cell, seed) for cell in cells for seed in seeds]
    records: list[RunRecord] = []
    if jobs <= 1:
        for cell, seed in tasks:
            records.append(runner(cell, seed, params_overrides))
            if progress:
                progress(records[-1])
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(runner, cell, seed, params_overrides) for cell, seed in tasks]
            for fut in as_completed(futures):
                records.append(fut.result())
                if progress:
                    progress(records[-1])
    return collect(cells, records)


def all_passed(results: list[CellResult]) -> bool:
    return bool(results) and all(r.passed for r in results)

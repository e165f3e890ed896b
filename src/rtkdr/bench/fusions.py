"""The fusions side by side (issue 12): the paper's blend, the Kalman filter, the filter + RTS smoother and the
factor graph over the filter's run (issue 25).

Every case (an accuracy preset, or a robustness cell, with a seed) is simulated
once; the three variants run on the same drive and are scored by the same
evaluator as ``rtkdr eval`` (:func:`rtkdr.eval.evaluate_drive`). The table shows
per case the lateral RMS and max, the worst tunnel/outage error and the share
within 3 h_std of each variant; the check is the issue's: the smoother's lateral
RMS is below the forward filter's in every case with a tunnel or an outage.
"""

from __future__ import annotations

import math
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

VARIANTS: tuple[tuple[str, str, str], ...] = (  # name, fusion.method, smoother ("": causal; graph.smoother)
    ("paper", "paper", ""),
    ("ekf", "ekf", ""),
    ("ekf+smoother", "ekf", "rts"),
    ("ekf+graph", "ekf", "graph"),
)


@dataclass(frozen=True)
class Case:
    """One simulated drive: a preset with GNSS/vehicle profiles and simulator overrides, and a seed."""

    label: str
    scenario: str
    seed: int
    gnss_profile: str = "rtk-10hz"
    vehicle_profile: str = "can-50hz"
    overrides: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class Figures:
    """One variant on one case (metres, shares in [0, 1]; nan where not applicable)."""

    lat_rms_m: float
    lat_max_m: float
    h_rms_m: float
    drift_max_m: float  # worst tunnel/outage segment: max horizontal error
    within_3sigma: float
    error: str = ""


@dataclass(frozen=True)
class CaseResult:
    case: Case
    has_outage: bool  # the evaluator found a tunnel or outage segment
    figures: dict[str, Figures]
    wall_s: float

    @property
    def smoother_better(self) -> bool | None:
        """The issue's check (None where it does not apply: no tunnel or outage)."""
        if not self.has_outage:
            return None
        a, b = self.figures["ekf+smoother"].lat_rms_m, self.figures["ekf"].lat_rms_m
        return math.isfinite(a) and math.isfinite(b) and a < b


def accuracy_cases(scenarios: tuple[str, ...], seeds: tuple[int, ...]) -> list[Case]:
    return [Case(label=s, scenario=s, seed=k) for s in scenarios for k in seeds]


def robustness_cases(cells, seeds: tuple[int, ...]) -> list[Case]:
    """Cases from :class:`rtkdr.bench.robustness.Cell` s."""
    return [Case(label=c.name, scenario=c.scenario, seed=k, gnss_profile=c.gnss_profile, vehicle_profile=c.vehicle_profile,
                 overrides=c.overrides) for c in cells for k in seeds]


def _figures(ev) -> Figures:
    f = ev.fused
    drifts = [d.max_error_m for d in f.drift if math.isfinite(d.max_error_m)]
    return Figures(lat_rms_m=f.lateral.rms_m, lat_max_m=f.lateral.max_m, h_rms_m=f.horizontal.rms_m,
                   drift_max_m=max(drifts) if drifts else math.nan, within_3sigma=f.within_3sigma)


def run_case(case: Case, params_overrides: dict | None = None) -> CaseResult:
    """Simulate the case once, run every variant on it, evaluate each (a module-level function: worker processes)."""
    from rtkdr.eval import evaluate_drive
    from rtkdr.io.drive import load_drive
    from rtkdr.replay import params_for_drive, run_drive
    from rtkdr.sim import simulate, write_drive

    t0 = time.perf_counter()
    sim = simulate(case.scenario, seed=case.seed, overrides=dict(case.overrides) or None,
                   gnss_profile=case.gnss_profile, vehicle_profile=case.vehicle_profile)
    figures: dict[str, Figures] = {}
    has_outage = False
    with tempfile.TemporaryDirectory(prefix="rtkdr-fusions-") as tmp:
        drive = load_drive(write_drive(sim, Path(tmp) / "drive"))
        for name, method, smoother in VARIANTS:
            try:
                chosen = {"fusion.method": method, **({"graph.smoother": smoother} if smoother else {})}
                params = params_for_drive(drive, None, {**(params_overrides or {}), **chosen})
                ev = evaluate_drive(run_drive(drive, params, smooth=bool(smoother)).track, drive)
            except Exception as exc:  # shown in the table: one broken variant must not hide the others
                nan = math.nan
                figures[name] = Figures(nan, nan, nan, nan, nan, error=f"{type(exc).__name__}: {exc}")
                continue
            figures[name] = _figures(ev)
            has_outage = has_outage or bool(ev.fused.drift)
    return CaseResult(case=case, has_outage=has_outage, figures=figures, wall_s=time.perf_counter() - t0)


def run_cases(cases: list[Case], jobs: int = 1, params_overrides: dict | None = None,
              progress: Callable[[CaseResult], None] | None = None) -> list[CaseResult]:
    """Every case, in ``jobs`` processes; results in the cases' order whatever the number of jobs."""
    if jobs <= 1:
        out = []
        for c in cases:
            out.append(run_case(c, params_overrides))
            if progress:
                progress(out[-1])
        return out
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(run_case, c, params_overrides) for c in cases]
        out = []
        for fut in futures:
            out.append(fut.result())
            if progress:
                progress(out[-1])
        return out


def all_passed(results: list[CaseResult]) -> bool:
    """The smoother beats the forward filter in every case with a tunnel or outage, and no variant failed."""
    return bool(results) and all(r.smoother_better is not False for r in results) and not any(
        f.error for r in results for f in r.figures.values())


def format_table(results: list[CaseResult], wall_s: float | None = None) -> str:
    """One row per case: each variant's lateral RMS / max, worst tunnel-or-outage error and 3-sigma share."""

    def f(v: float, fmt: str = "{:.2f}") -> str:
        return "-" if v is None or not math.isfinite(v) else fmt.format(v)

    names = [v[0] for v in VARIANTS]
    head = f"{'case':<52} {'seed':>4}  " + "  ".join(f"{n + ' lat RMS/max, drift, 3sig':>34}" for n in names) + "  smoother < ekf"
    lines = [head, "-" * len(head)]
    for r in results:
        cells = []
        for n in names:
            x = r.figures[n]
            pct = f(100 * x.within_3sigma, "{:.0f}")
            text = "ERROR: " + x.error[:27] if x.error else f"{f(x.lat_rms_m)}/{f(x.lat_max_m)}, {f(x.drift_max_m)}, {pct}%"
            cells.append(f"{text:>34}")
        verdict = {None: "n/a (no outage)", True: "PASS", False: "FAIL"}[r.smoother_better]
        lines.append(f"{r.case.label:<52} {r.case.seed:>4}  " + "  ".join(cells) + f"  {verdict}")
    applicable = [r for r in results if r.smoother_better is not None]
    n_better = sum(bool(r.smoother_better) for r in applicable)
    lines.append("")
    lines.append("lateral RMS / max [m], worst tunnel-or-outage max error [m], within 3 h_std [%]; same drives, same evaluator")
    lines.append(f"smoother below the forward filter in {n_better}/{len(applicable)} cases with a tunnel or outage"
                 + ("" if all_passed(results) else "  -> FAIL") + (f"  ({wall_s:.0f} s)" if wall_s is not None else ""))
    for n in names:
        vals = [r.figures[n].lat_rms_m for r in results if math.isfinite(r.figures[n].lat_rms_m)]
        if vals:
            lines.append(f"  {n:<14} mean lateral RMS over the cases {sum(vals) / len(vals):.3f} m")
    return "\n".join(lines)

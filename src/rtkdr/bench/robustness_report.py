"""The robustness benchmark's outputs: the plain-text PASS/FAIL table and the JSON document."""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import asdict
from pathlib import Path

from rtkdr.bench import criteria as C
from rtkdr.bench.criteria import Criterion, Score
from rtkdr.bench.robustness import PERCENTILE as C_P90
from rtkdr.bench.robustness import CellResult, all_passed

# column heading and value format per criterion (coverage and 3-sigma shares shown in %; "a/b": value/limit,
# where the limit differs per seed: it follows the GNSS-only figures or the oracle drift)
COLUMNS: dict[Criterion, tuple[str, str]] = {
    Criterion.COVERAGE: ("cover %", "pct"),
    Criterion.INIT: ("init s", "{:.1f}"),
    Criterion.LATERAL: ("lat m/lim", "vl3"),
    Criterion.LATERAL_TAIL: ("tail m/lim", "vl2"),
    Criterion.DIVERGENCE: ("max m/lim", "div"),
    Criterion.DRIFT: ("drift %/lim", "vl2"),
    Criterion.RECOVERY: ("recov x", "{:.2f}"),
    Criterion.STEPS: ("step m", "{:.2f}"),
    Criterion.SIGMA: ("3sig %", "pct"),
    Criterion.SIGMA_USEFUL: ("std/err", "{:.2f}"),
}
LEGEND = (
    f"cover %: positions from {C.INIT_WITHIN_S:g} s after the first moving usable fix on, >= {100 * C.COVERAGE_MIN:g}; "
    f"init s: from that fix to the first row past initialisation, <= {C.INIT_WITHIN_S:g};\n"
    "lat m/lim: lateral mean / its limit on the epochs GNSS covers: RTK classes GNSS-only + 0.02 m, dgps-1hz GNSS-only + 0.05 m, "
    "single-5hz 0.6 x GNSS-only, lying-multipath 0.5 x GNSS-only;\n"
    "tail m/lim: dgps-1hz lateral p95 <= GNSS-only p95, lying-multipath lateral max <= 3 m; "
    f"max m/lim: horizontal max with a fix in the last {C.RECENT_GNSS_S:g} s / max({C.DIVERGENCE_FLOOR_M:g}, "
    f"{C.DIVERGENCE_P95_FACTOR:g} x GNSS-only p95);\n"
    f"drift %/lim: error growth through tunnels/outages >= {C.DRIFT_MIN_LENGTH_M:g} m, % of length, <= max({C.DRIFT_PCT_MAX:g} %, "
    f"{C.DRIFT_ORACLE_FACTOR:g} x oracle drift: DR from the true entry pose with the true offset and scale);\n"
    f"recov x: max error {C.RECOVERY_DELAY_S:g}-{C.RECOVERY_DELAY_S + C.RECOVERY_WINDOW_S:g} s after GNSS returns / "
    f"max({C.RECOVERY_FLOOR_M:g} m, GNSS-only max there), <= {C.RECOVERY_FACTOR:g}; "
    f"step m: largest step beyond the distance driven, from initialisation on, <= {C.STEP_EXCESS_MAX_M:g};\n"
    f"3sig %: within 3 x h_std, >= {100 * C.WITHIN_3SIGMA_MIN:g}; std/err: median h_std / median horizontal error, "
    f"<= {C.SIGMA_USEFUL_MAX:g}.\n"
    "Each column: the worst seed (it decides PASS); with several seeds the line below gives the 90th percentile "
    "(nearest rank, by distance to the limit) and the worst seed's number; '-': nothing to judge. Reasons: docs/benchmarks.md."
)
COL_W = 16
NAME_W = 38


def _width(c: Criterion) -> int:
    return COL_W + 2 if c in (Criterion.DIVERGENCE, Criterion.LATERAL) else COL_W  # "1155.3/42 FAIL" needs the room


def format_value(s: Score) -> str:
    """The score's value as the table shows it (``-`` when not applicable)."""
    if not s.applicable:
        return "-"
    fmt = COLUMNS[s.criterion][1]
    pair = fmt == "div" or fmt.startswith("vl")
    lim_fmt = "{:.0f}" if fmt == "div" else "{:." + fmt[2:] + "f}" if pair else ""
    limit = lim_fmt.format(s.limit) if pair and math.isfinite(s.limit) else ""
    if math.isnan(s.value) or math.isinf(s.value):
        v = "nan" if math.isnan(s.value) else "inf"
        return f"{v}/{limit}" if limit else v
    if abs(s.value) >= 1e4:  # a diverged run: keep the column narrow
        return f"{s.value:.2e}" + (f"/{limit}" if limit else "")
    if fmt == "pct":
        return f"{100 * s.value:.1f}"
    if fmt == "div":
        return f"{s.value:.1f}/{limit}"
    if pair:
        return ("{:." + fmt[2:] + "f}").format(s.value) + f"/{limit}"
    return fmt.format(s.value)


def format_table(results: list[CellResult], wall_s: float | None = None) -> str:
    """One row per cell (worst seed per criterion, value and PASS/FAIL), failure details, a summary line."""
    head = f"{'cell':<{NAME_W}}" + "".join(f"{COLUMNS[c][0]:>{_width(c)}}" for c in Criterion) + "  cell"
    lines = [head, "-" * len(head)]
    for r in results:
        cols = "".join(" " + f"{format_value(s) + (' PASS' if s.passed else ' FAIL'):>{_width(s.criterion) - 1}}" for _, s in r.worst)
        lines.append(f"{r.cell.name:<{NAME_W}}{cols}  {'PASS' if r.passed else 'FAIL'}")
        if len(r.runs) > 1 and r.p90:
            worst_seed = dict((s.criterion, seed) for seed, s in r.worst)
            p90 = "".join(" " + f"{format_value(s) + f' s{worst_seed[s.criterion]}':>{_width(s.criterion) - 1}}" for _, s in r.p90)
            lines.append(f"{f'  p{C_P90:g} of {len(r.runs)}, worst seed':<{NAME_W}}{p90}")
    lines += ["", LEGEND]
    details = []
    for r in results:
        for run in r.runs:
            if run.error:
                details.append(f"  {r.cell.name} seed {run.seed}: ERROR {run.error}")
                continue
            for s in run.scores:
                if not s.passed:
                    op = ">=" if C.HIGHER_IS_BETTER.get(s.criterion, False) else "<="
                    details.append(f"  {r.cell.name} seed {run.seed}: {s.criterion} {s.value:.4g} (needs {op} {s.limit:.4g})"
                                   + (f"  {s.detail}" if s.detail else ""))
    if details:
        lines += ["", "failures:", *details]
    n_pass = sum(r.passed for r in results)
    n_runs = sum(len(r.runs) for r in results)
    failing = Counter(s.criterion.value for r in results for _, s in r.worst if not s.passed)
    summary = f"{n_pass}/{len(results)} cells PASS ({n_runs} runs"
    summary += f", {wall_s:.0f} s)" if wall_s is not None else ")"
    if failing:
        summary += "; failing criteria (cells): " + ", ".join(f"{k} {v}" for k, v in sorted(failing.items()))
    lines += ["", summary + ("" if all_passed(results) else "  -> FAIL")]
    return "\n".join(lines)


def _clean(x):
    """JSON has no nan/inf: they become null (and a string for inf, which means 'never')."""
    if isinstance(x, float):
        return None if math.isnan(x) else ("inf" if x == math.inf else "-inf" if x == -math.inf else x)
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def to_json(results: list[CellResult], wall_s: float | None = None) -> dict:
    """The whole benchmark as a JSON-able document: every run's scores and figures, each cell's verdict."""
    cells = []
    for r in results:
        cells.append({
            "cell": r.cell.name, "scenario": r.cell.scenario, "gnss_profile": r.cell.gnss_profile,
            "vehicle_profile": r.cell.vehicle_profile, "overrides": dict(r.cell.overrides), "passed": r.passed,
            "worst": [{"seed": seed, **asdict(s)} for seed, s in r.worst],
            "p90": [{"seed": seed, **asdict(s)} for seed, s in r.p90],
            "runs": [{**asdict(run), "passed": run.passed} for run in r.runs],
        })
    doc = {"passed": all_passed(results), "n_cells": len(results), "n_cells_passed": sum(r.passed for r in results),
           "wall_s": wall_s, "cells": cells}
    return _clean(doc)


def write_json(results: list[CellResult], path: str | Path, wall_s: float | None = None) -> Path:
    path = Path(path)
    path.write_text(json.dumps(to_json(results, wall_s), indent=1) + "\n", encoding="utf-8")
    return path

"""The robustness benchmark (issue 11, point 9; also: `rtkdr bench robustness`); exit 1 on any FAIL.

    .venv/bin/python benchmarks/robustness.py [--cell NAME_OR_PATTERN ...] [--seed N ...] [--seeds A-B] [--jobs 2]
                                               [--json FILE] [--set key=value ...] [--smooth] [--list]

Default seeds 0-9 (the README's figures); criteria and their reasons: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time

from rtkdr.bench.robustness import SEEDS, CellSelectionError, SeedRangeError, parse_seeds, run_matrix, run_one, select_cells
from rtkdr.bench.robustness_report import format_table, write_json
from rtkdr.core.config import parse_override


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", nargs="+", default=None, help="cell names or shell patterns (default: the whole matrix)")
    ap.add_argument("--seed", type=int, nargs="+", default=None, help="seeds (default 0-9)")
    ap.add_argument("--seeds", default=None, metavar="A-B", help="a seed range, e.g. 0-9, added to any --seed")
    ap.add_argument("--smooth", action="store_true", help="score the offline track (rtkdr run --smooth)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--json", default=None, help="also write every run's scores to this JSON file")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="estimator parameter override key=value")
    ap.add_argument("--list", action="store_true", help="print the cell names and exit")
    args = ap.parse_args()
    try:
        cells = select_cells(args.cell)
    except CellSelectionError as exc:
        ap.error(str(exc))
    if args.list:
        print("\n".join(c.name for c in cells))
        return 0
    try:
        ranged = parse_seeds(args.seeds) if args.seeds is not None else ()
    except SeedRangeError as exc:
        ap.error(str(exc))
    if any(k < 0 for k in args.seed or ()):
        ap.error("--seed must be 0 or more")
    seeds = tuple(sorted(set(args.seed or ()) | set(ranged))) if (args.seed or ranged) else SEEDS
    n_all = len(cells) * len(seeds)
    done = []

    def progress(rec) -> None:
        done.append(rec)
        print(f"  [{len(done)}/{n_all}] {rec.cell} seed {rec.seed} {'ok' if rec.passed else 'FAIL'} ({rec.wall_s:.1f} s)",
              file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    runner = functools.partial(run_one, smooth=True) if args.smooth else None
    results = run_matrix(cells, seeds, max(1, args.jobs), dict(parse_override(s) for s in args.sets), progress, runner=runner)
    wall = time.perf_counter() - t0
    print(format_table(results, wall))
    if args.json:
        print(f"wrote {write_json(results, args.json, wall)}", file=sys.stderr)
    return 0 if all(r.passed for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())

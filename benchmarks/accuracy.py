"""The accuracy benchmark over the simulator's suite (also: `rtkdr bench accuracy`); exit 1 on any FAIL.

    .venv/bin/python benchmarks/accuracy.py [--seeds 0 1 2] [--scenario open-highway ...] [--set key=value ...]
"""

from __future__ import annotations

import argparse
import sys
import time

from rtkdr.bench.accuracy import SCENARIOS, all_passed, format_table, run_suite
from rtkdr.core.config import parse_override


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--scenario", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    ap.add_argument("--set", dest="sets", action="append", default=[], help="estimator parameter override key=value")
    args = ap.parse_args()
    t0 = time.perf_counter()
    summaries = run_suite(args.seeds, tuple(args.scenario), dict(parse_override(s) for s in args.sets),
                          progress=lambda m: print(f"  {m}", file=sys.stderr, flush=True))
    print(format_table(summaries))
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0 if all_passed(summaries) else 1  # non-zero on any FAIL, like `rtkdr bench accuracy`


if __name__ == "__main__":
    sys.exit(main())

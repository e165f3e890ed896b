"""A 10-hour looping drive through the engine: flat memory and numeric health far from the origin.

    .venv/bin/python benchmarks/longrun.py [--hours 10] [--checkpoint 1] [--no-trace]

Runs the same noise-free drive at the plane origin and 1e6 m east / 4e6 m north of it
(rtkdr.bench.longrun) and prints peak RSS and tracemalloc at each checkpoint, the yaw and
heading ranges, the time-stamp resolution and the far-vs-origin difference.
"""

from __future__ import annotations

import argparse

from rtkdr.bench.longrun import run_pair, table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=10.0)
    ap.add_argument("--checkpoint", type=float, action="append", default=None, help="hours at which memory is reported (default 1)")
    ap.add_argument("--no-trace", action="store_true", help="without tracemalloc (about 2x faster)")
    a = ap.parse_args()
    run = run_pair(a.hours, checkpoints_h=tuple(a.checkpoint or [1.0]), trace=not a.no_trace)
    print(table(run))


if __name__ == "__main__":
    main()

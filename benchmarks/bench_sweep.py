"""Sweep throughput: cases per second of paper-robustness with 1 and 2 local workers.

    python benchmarks/bench_sweep.py [--cases 8] [--repeats 3] [--workers 1 2]

(with l1wbc installed, or PYTHONPATH=. from the repository root).

Runs the first ``--cases`` cases of the built-in ``paper-robustness`` sweep (each case is
two full 10 s runs, pd and l1pd) through the local engine into a fresh folder, end to
end: pool start-up, simulation, Parquet part files and compaction. Prints the median
over ``--repeats`` of cases/s and runs/s per worker count, and the scaling against the
first worker count.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import tempfile
from pathlib import Path

from scenarios.sweep.engine import run_sweep
from scenarios.sweep.spec import load_sweep


def cases_per_second(n_cases: int, workers: int, repeats: int) -> list[float]:
    """Cases/s of each repeat (fresh output folder every time)."""
    full = load_sweep("paper-robustness")
    sweep = dataclasses.replace(full, cases=full.cases[:n_cases])
    rates = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            summary = run_sweep(sweep, Path(tmp) / "out", workers=workers, progress=False)
            assert summary.computed == n_cases * len(sweep.controllers)
            rates.append(n_cases / summary.wall_s)
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    print(f"paper-robustness, first {args.cases} cases x 2 controllers (10 s runs), "
          f"median of {args.repeats}; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"{'workers':>7}  {'cases/s':>8}  {'runs/s':>7}  {'s/case':>7}  {'scaling':>7}")
    base = None
    for workers in args.workers:
        rate = statistics.median(cases_per_second(args.cases, workers, args.repeats))
        base = base or rate
        print(f"{workers:>7}  {rate:8.3f}  {2 * rate:7.3f}  {1 / rate:7.2f}  "
              f"{rate / base:6.2f}x")


if __name__ == "__main__":
    main()

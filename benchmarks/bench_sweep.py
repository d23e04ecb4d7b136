"""Sweep throughput: batched rows against the same rows one after another, in one process.

    python benchmarks/bench_sweep.py [--cases 56] [--repeats 1] [--workers 2]

(with l1wbc installed, or PYTHONPATH=. from the repository root).

On the first ``--cases`` cases of the built-in ``paper-robustness`` sweep (each case is
two 10 s runs, pd and l1pd), in one process:

* ``per case``: every row through :func:`scenarios.sweep.worker.run_row` (simulate +
  metrics), one after another: the reference path;
* ``batched``: the same rows as the sweep engine plans them (:func:`plan`: one batch per
  controller) run one after another;

then end to end through :func:`run_sweep` (what ``l1wbc sweep`` does: the pool, Parquet
parts, compaction), batched, with ``--workers`` processes. The rows of the two in-process
paths are compared (all columns but the timings, to 1e-9) before any time is printed.
Prints the median wall time of each and its speed-up over ``per case``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from scenarios.sweep.engine import pending_tasks, plan, run_sweep
from scenarios.sweep.spec import load_sweep


def _rows(units) -> list[dict]:
    rows = []
    for unit in units:
        result = unit.run()
        rows.extend(result if isinstance(result, list) else [result])
    return sorted(rows, key=lambda r: (r["case_id"], r["controller"]))


def _same(a: list[dict], b: list[dict]) -> None:
    for x, y in zip(a, b, strict=True):
        for key, value in y.items():
            if key == "wall_time_s":
                continue
            other = x[key]
            if isinstance(value, float):
                same = (math.isnan(value) and math.isnan(other)) or math.isclose(
                    other, value, rel_tol=1e-9, abs_tol=1e-9)
            else:
                same = other == value
            if not same:
                raise AssertionError(f"{y['case_id']} {y['controller']} {key}: batched "
                                     f"{other!r} != per case {value!r}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=56)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    full = load_sweep("paper-robustness")
    sweep = dataclasses.replace(full, cases=full.cases[:args.cases])
    tasks = pending_tasks(sweep, set())
    walls: dict[str, list[float]] = {"per case": [], "batched": [], "l1wbc sweep": []}
    for _ in range(args.repeats):
        start = time.perf_counter()
        reference = _rows(tasks)
        walls["per case"].append(time.perf_counter() - start)
        start = time.perf_counter()
        batched = _rows(plan(tasks, workers=1))
        walls["batched"].append(time.perf_counter() - start)
        _same(batched, reference)
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            run_sweep(sweep, Path(tmp) / "out", workers=args.workers, progress=False)
            walls["l1wbc sweep"].append(time.perf_counter() - start)
    print(f"paper-robustness, {args.cases} cases x 2 controllers = {len(tasks)} rows of 10 s; "
          f"median of {args.repeats}; {platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}; batched rows equal the per-case rows")
    print("| path | wall [s] | rows/s | speed-up |")
    print("|---|---|---|---|")
    base = statistics.median(walls["per case"])
    for name, values in walls.items():
        wall = statistics.median(values)
        label = f"{name} ({args.workers} workers)" if name == "l1wbc sweep" else name
        print(f"| {label} | {wall:.1f} | {len(tasks) / wall:.1f} | {base / wall:.1f}x |")


if __name__ == "__main__":
    main()

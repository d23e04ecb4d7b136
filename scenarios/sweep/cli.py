"""The ``l1wbc sweep`` and ``l1wbc sweep-plot`` subcommands (registered by scenarios.cli).

Bad input raises :class:`scenarios.schema.ScenarioError` before any case runs; the main
CLI turns it into one message and exit code 2. ``sweep`` exits 1 when a run is missing or
ended as ``error`` or ``timeout`` (a ``diverged`` run is a result, not a failure), and
128 + N when stopped by SIGTERM or SIGHUP (N), its pool shut down and its rows kept.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scenarios.sweep.spec import builtin_sweeps, load_sweep

FAILED = ("error", "timeout")
"""Row statuses that make ``l1wbc sweep`` exit 1."""


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep`` and ``sweep-plot`` to the subparsers ``sub``."""
    sweep = sub.add_parser(
        "sweep", help="run a parameter sweep in parallel, results to Parquet",
        epilog="exit codes: 0 every run finished (ok or diverged: divergence is a result); "
               "1 a run ended as error or timeout, or is missing (see the status and error "
               "columns; --resume runs only missing rows); 2 bad input (one message, "
               "before any case runs), or --out is in use by another sweep; 129/143 stopped "
               "by SIGHUP/SIGTERM (the rows done are kept: --resume completes them). "
               "--resume moves unreadable files of --out to --out/quarantine and computes "
               "their rows again; part files another sweep wrote are never used or removed")
    sweep.add_argument("sweep", help="sweep TOML file or built-in name "
                       f"({', '.join(builtin_sweeps())})")
    sweep.add_argument("--workers", type=int, metavar="N",
                       help="local worker processes (default: all cores)")
    sweep.add_argument("--engine", default="local", help="local (default) or dask")
    sweep.add_argument("--scheduler", metavar="ADDRESS",
                       help="Dask scheduler address, e.g. tcp://host:8786 (--engine dask)")
    sweep.add_argument("--out", type=Path, help="output folder (default: results/sweeps/NAME)")
    sweep.add_argument("--resume", action="store_true",
                       help="run only the rows missing from --out")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    sweep.add_argument("--per-case", action="store_true",
                       help="run every row on its own (the reference path) instead of "
                            "stepping the planar robot's pd/l1 rows together")

    plot = sub.add_parser("sweep-plot", help="heatmaps / curves of a sweep's metric (PNG)")
    plot.add_argument("dir", type=Path, help="a sweep's output folder")
    plot.add_argument("--metric", default="rms_error_mm")
    plot.add_argument("--x", metavar="KEY", help="axis key along x")
    plot.add_argument("--y", metavar="KEY", help="axis key along y (heatmap)")
    plot.add_argument("--png", type=Path, help="output file (default: DIR/sweep_METRIC.png)")


def run(args: argparse.Namespace) -> int:
    """Dispatch ``sweep`` / ``sweep-plot``; returns the exit code."""
    # Imported here so that the other l1wbc commands do not pay for pandas/pyarrow/mpl.
    from scenarios.sweep.engine import run_sweep
    from scenarios.sweep.plot import plot_sweep
    from scenarios.sweep.store import read_results

    if args.command == "sweep-plot":
        print(f"wrote {plot_sweep(args.dir, args.metric, args.x, args.y, args.png)}")
        return 0
    sweep = load_sweep(args.sweep)
    out = args.out or Path("results") / "sweeps" / sweep.name
    n_rows = len(sweep.cases) * len(sweep.controllers)

    def announce() -> None:  # once every flag and --out are checked: bad input prints one line
        print(f"sweep {sweep.name}: {len(sweep.cases)} cases x {len(sweep.controllers)} "
              f"controllers = {n_rows} runs -> {out}/", flush=True)

    summary = run_sweep(sweep, out, engine=args.engine, workers=args.workers,
                        scheduler=args.scheduler, resume=args.resume,
                        progress=False if args.no_progress else None,
                        batch=not args.per_case, announce=announce)
    frame = read_results(out)
    counts = frame["status"].value_counts().to_dict() if len(frame) else {}
    print(f"ran {summary.computed} runs in {summary.wall_s:.1f} s "
          f"({summary.rows_per_s:.2f} runs/s), {summary.skipped} already done; "
          f"status of all {len(frame)}: {counts}")
    print(f"wrote {out}/results.parquet")
    code = 0
    failed = {status: counts[status] for status in FAILED if counts.get(status)}
    if failed:  # the error column says why; a diverged run is a result, not a failure
        print(f"l1wbc: {sum(failed.values())} runs failed ({failed}); see the status and "
              f"error columns of {out}/results.parquet", file=sys.stderr)
        code = 1
    missing = n_rows - len(frame)
    if missing:
        print(f"l1wbc: {missing} runs are missing; run again with --resume", file=sys.stderr)
        code = 1
    return code

"""Run our tick and PlaCo's back to back, alternating, and print the ratios.

    python3 benchmarks/placo/compare.py [--rounds 2] [--placo-venv /tmp/placo-venv]
                                        [--ticks 3000] [--repeats 3] [--json FILE]

Each round runs ``bench_placo.py`` (PlaCo's venv), ``benchmarks/bench_wbc.py`` (ours),
then ``bench_placo.py`` again, each with one BLAS thread, so each of our runs is bracketed
by two PlaCo runs in the same few minutes; a round's ratio is our tick over the mean of
its two PlaCo ticks. Absolute times on a shared 2-core machine swing by tens of percent
within minutes (and a neighbour's test run doubles them): quote the ratios, and the spread
over rounds. Each run also reports how many cores other processes kept busy meanwhile
(from /proc/stat): a round with more than ~0.1 is not a quiet one. Needs only the standard
library; ``problem.json`` and ``replay.npz`` must exist (``export_problem.py``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
KEYS = ("standing", "walking")


def _busy_seconds() -> float | None:
    """CPU seconds the whole machine has been busy (Linux /proc/stat), or None."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
    except OSError:
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = (int(x) for x in fields[:8])
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


SOURCES = ("wbc", "l1", "robots", "scenarios", "benchmarks/bench_wbc.py", "benchmarks/floor.py")
"""What bench_wbc.py (and export_problem.py) run of our tree."""


def source_digest(root: Path) -> str:
    """sha256 over the paths and bytes of the .py and .toml files of SOURCES under ``root``:
    the same digest means the same code of ours (export_problem.py records it)."""
    digest = hashlib.sha256()
    for entry in SOURCES:
        path = root / entry
        files = sorted(f for f in path.rglob("*") if f.suffix in (".py", ".toml")) \
            if path.is_dir() else [path]
        for f in files:
            digest.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
    return digest.hexdigest()


def code_state(root: Path) -> dict:
    """Which code ``root`` holds: the source digest and, in a git checkout, the commit and
    the uncommitted files among SOURCES (a ``git archive`` snapshot has no .git)."""
    state: dict = {"root": str(root), "sources_sha256": source_digest(root)}
    if (root / ".git").exists() and shutil.which("git"):
        def git(*args: str) -> str:
            return subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                                  text=True, check=False,  # no index.lock: read only
                                  env=dict(os.environ, GIT_OPTIONAL_LOCKS="0")).stdout

        state["commit"] = git("rev-parse", "HEAD").strip()
        state["uncommitted"] = [line[3:] for line in git(
            "status", "--porcelain", "--", *SOURCES).splitlines() if line]
    return state


def run(cmd: list[str], out: Path, pythonpath: Path | None = None) -> dict:
    """Run one benchmark; its JSON, plus ``other_cores``: the mean number of cores that
    processes other than the benchmark kept busy meanwhile (a noise indicator)."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    busy, children, start = _busy_seconds(), os.times(), time.monotonic()
    done = subprocess.run([*cmd, "--json", str(out)], cwd=ROOT, env=env, text=True,
                          capture_output=True)
    wall = time.monotonic() - start
    after = os.times()
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{done.stdout}\n{done.stderr}")
    print(done.stdout, end="", flush=True)
    result = json.loads(out.read_text())
    if busy is not None:
        own = (after.children_user - children.children_user
               + after.children_system - children.children_system)
        result["other_cores"] = max(0.0, (_busy_seconds() - busy - own) / wall)
        print(f"(other processes kept {result['other_cores']:.2f} cores busy during this "
              f"{wall:.0f} s run)", flush=True)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--placo-venv", type=Path, default=Path("/tmp/placo-venv"))
    parser.add_argument("--ours-python", type=Path, default=ROOT / ".venv" / "bin" / "python")
    parser.add_argument("--ours-root", type=Path, default=ROOT,
                        help="the tree whose bench_wbc.py and packages are timed (default this "
                        "checkout; e.g. a `git archive HEAD` extracted elsewhere, then run "
                        "export_problem.py with PYTHONPATH set to it too)")
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", metavar="FILE", help="also write every run and the ratios")
    parser.add_argument("--pace", action="store_true",
                        help="both sides start each tick at its 1 ms slot (bench_wbc.py --pace)")
    args = parser.parse_args()
    common = ["--ticks", str(args.ticks), "--repeats", str(args.repeats)]
    pace = ["--pace"] if args.pace else []
    placo_cmd = [str(args.placo_venv / "bin" / "python"), str(HERE / "bench_placo.py"), *common,
                 *pace]
    ours_root = args.ours_root.resolve()
    ours_cmd = [str(args.ours_python), str(ours_root / "benchmarks" / "bench_wbc.py"), *common,
                *pace]
    pythonpath = None if ours_root == ROOT else ours_root
    code = code_state(ours_root)
    print(f"ours: {code}", flush=True)
    if code.get("uncommitted"):
        print("warning: ours runs uncommitted changes: " + ", ".join(code["uncommitted"]),
              flush=True)
    exported = json.loads((HERE / "problem.json").read_text()).get("l1wbc", {})
    if exported.get("sources_sha256") != code["sources_sha256"]:
        sys.exit(f"replay.npz was exported from other code ({exported or 'unrecorded'}) than "
                 f"the one to time ({code}): rerun export_problem.py against {ours_root}")
    rounds = []
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        for k in range(args.rounds):
            print(f"=== round {k + 1}: PlaCo", flush=True)
            before = run(placo_cmd, tmp / "placo-a.json")
            print(f"=== round {k + 1}: ours (bench_wbc.py)", flush=True)
            ours = run(ours_cmd, tmp / "ours.json", pythonpath)
            print(f"=== round {k + 1}: PlaCo", flush=True)
            after = run(placo_cmd, tmp / "placo-b.json")
            row = {"placo_before": before, "ours": ours, "placo_after": after, "ratio": {}}
            for key in KEYS:
                for stat in ("median_us", "p99_us"):
                    placo = 0.5 * (before[key][stat] + after[key][stat])
                    row["ratio"].setdefault(key, {})[stat] = ours[key][stat] / placo
            rounds.append(row)
    if source_digest(ours_root) != code["sources_sha256"]:
        print(f"warning: the code under {ours_root} changed during the rounds", flush=True)
        code["changed_during_rounds"] = True
    print(f"\n{'':10s} {'ours med':>9s} {'PlaCo med':>10s} {'ratio':>6s}   "
          f"{'ours p99':>9s} {'PlaCo p99':>10s} {'ratio':>6s}   other cores (P/o/P)")
    for k, row in enumerate(rounds):
        for key in KEYS:
            cells = []
            for stat in ("median_us", "p99_us"):
                placo = 0.5 * (row["placo_before"][key][stat] + row["placo_after"][key][stat])
                cells.append(f"{row['ours'][key][stat]:9.1f} {placo:10.1f} "
                             f"{row['ratio'][key][stat]:5.2f}x")
            noise = "/".join(f"{row[n].get('other_cores', float('nan')):.2f}"
                             for n in ("placo_before", "ours", "placo_after"))
            print(f"{key:8s} {k + 1:1d} " + "   ".join(cells) + f"   {noise}")
    summary = {key: {stat: statistics.median(r["ratio"][key][stat] for r in rounds)
                     for stat in ("median_us", "p99_us")} for key in KEYS}
    for key in KEYS:
        spread = [r["ratio"][key]["median_us"] for r in rounds]
        print(f"{key}: our tick / PlaCo tick = {summary[key]['median_us']:.2f}x median "
              f"(rounds {min(spread):.2f}-{max(spread):.2f}), "
              f"{summary[key]['p99_us']:.2f}x p99")
    for key in KEYS:  # ours' whole control period: the tick and its after_tick()
        cycles = [r["ours"][key].get("cycle_p99_us") for r in rounds]
        if all(c is not None for c in cycles):
            medians = [r["ours"][key]["cycle_median_us"] for r in rounds]
            print(f"{key}: our cycle (tick + after_tick) {min(medians):.1f}-{max(medians):.1f}"
                  f" us median, p99 {min(cycles):.1f}-{max(cycles):.1f} us")
    if args.json:
        Path(args.json).write_text(json.dumps({"ours_code": code, "rounds": rounds,
                                               "ratio": summary}, indent=2) + "\n")


if __name__ == "__main__":
    main()

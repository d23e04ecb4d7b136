"""Start-up time of the CLI against the floor of importing numpy and Pinocchio.

    python benchmarks/bench_startup.py [--repeats 7]

Each command runs in a fresh interpreter; the table gives the median wall time over the
repeats (run interleaved, so machine noise hits all rows alike) and the ratio to the
floor, ``python -c "import numpy, pinocchio"``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

CLI = str(Path(sys.executable).parent / "l1wbc")
COMMANDS = {
    "import numpy, pinocchio (floor)": [sys.executable, "-c", "import numpy, pinocchio"],
    "l1wbc --help": [CLI, "--help"],
    "l1wbc list": [CLI, "list"],
    "import scenarios.cli": [sys.executable, "-c", "import scenarios.cli"],
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for _ in range(args.repeats):
        for name, command in COMMANDS.items():
            start = time.perf_counter()
            subprocess.run(command, check=True, capture_output=True)
            times[name].append(time.perf_counter() - start)
    floor = statistics.median(times["import numpy, pinocchio (floor)"])
    print(f"median of {args.repeats} interleaved runs")
    print(f"{'command':34s} {'wall [s]':>9s} {'x floor':>8s}")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"{name:34s} {median:9.3f} {median / floor:8.2f}")


if __name__ == "__main__":
    main()

"""A 10 s B1 + Z1 walking run, plant included, against real time.

    python benchmarks/bench_walk_run.py [--repeats 3] [--duration 10]

Runs ``b1z1-walk-carry`` (trot at 0.3 m/s with an unknown 30 kg load, the tool's and the
trunk's L1 loops, the force MPC in its worker) for ``--duration`` simulated seconds with
``l1pd``, its tool command stretched to the run, through :func:`scenarios.runner.simulate`
(the Pinocchio contact plant at 0.5 ms substeps, the log, the checks), and prints the
median wall time over the simulated time (1.0 = real time) and how it splits between the
contact plant's steps and the rest (the controller's ticks and the runner). One BLAS
thread, as a run uses.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

from robots.contact_plant import ContactPlant
from scenarios.build import load_scenario
from scenarios.runner import simulate


def timed_run(duration: float) -> tuple[float, float, str]:
    """(wall time of the run [s], of the plant's steps [s], the run's status)."""
    spent = [0.0]
    step = ContactPlant.step

    def timed_step(self, tau, dt):
        start = time.perf_counter()
        try:
            return step(self, tau, dt)
        finally:
            spent[0] += time.perf_counter() - start

    speed = 0.3  # b1z1-walk-carry's gait.speed [m/s], from its start at 0.5 s
    s = load_scenario("b1z1-walk-carry", [
        f"duration={duration}", f"command.t_end={duration}",
        f"command.delta=[{speed * (duration - 0.5):.6g}, 0.0, 0.0]"])
    ContactPlant.step = timed_step
    try:
        start = time.perf_counter()
        log = simulate(s, "l1pd")
        wall = time.perf_counter() - start
    finally:
        ContactPlant.step = step
    return wall, spent[0], log.status


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        runs = [timed_run(args.duration) for _ in range(args.repeats)]
    statuses = {status for _, _, status in runs}
    wall = statistics.median(w for w, _, _ in runs)
    plant = statistics.median(p for _, p, _ in runs)
    print(f"b1z1-walk-carry, l1pd, {args.duration:g} s simulated; python "
          f"{platform.python_version()}, {platform.machine()}; median of {args.repeats} "
          f"(status {', '.join(sorted(statuses))})")
    print("| part | wall [s] | x real time |")
    print("|---|---|---|")
    for part, seconds in (("whole run", wall), ("contact plant's steps", plant),
                          ("the rest (controller ticks, runner)", wall - plant)):
        print(f"| {part} | {seconds:.2f} | {seconds / args.duration:.2f} |")


if __name__ == "__main__":
    main()

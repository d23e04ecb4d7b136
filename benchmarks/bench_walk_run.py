"""A 10 s B1 + Z1 walking run, plant included, against real time.

    python benchmarks/bench_walk_run.py [--repeats 3] [--duration 10] [--scenario NAME]

Runs ``b1z1-walk-carry`` (trot at 0.3 m/s with an unknown 30 kg load, the tool's and the
trunk's L1 loops, the force MPC in its worker) for ``--duration`` simulated seconds with
``l1pd``, its tool command stretched to the run, through :func:`scenarios.runner.simulate`
(the Pinocchio contact plant at 0.5 ms substeps, the log, the checks), and prints the
median wall time over the simulated time (1.0 = real time) and how it splits between the
contact plant's steps and the rest (the controller's ticks and the runner), with the
plant's internal steps compiled (:mod:`robots.compiled_contact`) and on their Python path,
runs interleaved. One BLAS thread, as a run uses. ``--scenario`` times another walking
scenario instead, at its own duration (``b1z1-rough``: the plant on a shaped ground).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

from robots.contact_plant import ContactPlant
from scenarios.build import load_scenario
from scenarios.runner import simulate


def load(name: str, duration: float):
    """``b1z1-walk-carry`` stretched to ``duration`` [s], or scenario ``name`` as it is."""
    if name != "b1z1-walk-carry":
        return load_scenario(name)
    speed = 0.3  # b1z1-walk-carry's gait.speed [m/s], from its start at 0.5 s
    return load_scenario(name, [
        f"duration={duration}", f"command.t_end={duration}",
        f"command.delta=[{speed * (duration - 0.5):.6g}, 0.0, 0.0]"])


def timed_run(s, compiled_step: bool) -> tuple[float, float, str]:
    """(wall time of the run [s], of the plant's steps [s], the run's status), the plant's
    internal steps compiled or on their Python path."""
    spent = [0.0]
    step, init = ContactPlant.step, ContactPlant.__init__

    def timed_step(self, tau, dt):
        start = time.perf_counter()
        try:
            return step(self, tau, dt)
        finally:
            spent[0] += time.perf_counter() - start

    def chosen_init(self, *args, **kwargs):
        init(self, *args, **kwargs, compiled_step=compiled_step)
        if compiled_step and self.step_path != "compiled":
            raise SystemExit("the compiled contact step is not available here")

    ContactPlant.step, ContactPlant.__init__ = timed_step, chosen_init
    try:
        start = time.perf_counter()
        log = simulate(s, "l1pd")
        wall = time.perf_counter() - start
    finally:
        ContactPlant.step, ContactPlant.__init__ = step, init
    return wall, spent[0], log.status


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--scenario", default="b1z1-walk-carry")
    args = parser.parse_args()
    s = load(args.scenario, args.duration)
    duration = s.duration
    from threadpoolctl import threadpool_limits

    runs: dict[bool, list[tuple[float, float, str]]] = {True: [], False: []}
    with threadpool_limits(1):
        for _ in range(args.repeats):  # interleaved: both paths see the same machine
            for compiled_step in (True, False):
                runs[compiled_step].append(timed_run(s, compiled_step))
    statuses = {status for path in runs.values() for _, _, status in path}
    print(f"{args.scenario}, l1pd, {duration:g} s simulated; python "
          f"{platform.python_version()}, {platform.machine()}; median of {args.repeats} "
          f"(status {', '.join(sorted(statuses))})")
    print("| plant's step | part | wall [s] | x real time |")
    print("|---|---|---|---|")
    for compiled_step in (True, False):
        wall = statistics.median(w for w, _, _ in runs[compiled_step])
        plant = statistics.median(p for _, p, _ in runs[compiled_step])
        path = "compiled" if compiled_step else "python"
        for part, seconds in (("whole run", wall), ("contact plant's steps", plant),
                              ("the rest (controller ticks, runner)", wall - plant)):
            print(f"| {path} | {part} | {seconds:.2f} | {seconds / duration:.2f} |")


if __name__ == "__main__":
    main()

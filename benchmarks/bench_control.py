"""Control-step and scenario timing (median of repeated runs, printed as a table).

    python benchmarks/bench_control.py [--repeats 5]

* control step: one call of the task-space controller plus the J^T allocation,
  with the controller's Pinocchio kinematics at the measured state (what runs at 1 kHz
  on a robot), median over 10,000 steps along a real rollout;
* scenario: wall time of one 10 s paper scenario (10,000 control steps, RK4 plant at
  2 kHz) and its real-time factor (simulated seconds per wall second).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

from scenarios import build
from scenarios.build import load_scenario
from scenarios.runner import simulate


def control_step_us(controller: str, steps: int = 10_000) -> float:
    """Median time of kinematics + controller + allocation for one step [us]."""
    s = load_scenario("paper-fig4")
    log = simulate(s, controller)
    robot = build.controller_robot(s)
    ctrl = build.task_controller(controller, s)
    alloc = build.allocator(s)
    alloc.reset(robot)
    reference = build.command(s, robot.kinematics(log.q[0], log.v[0]).task.position)
    ctrl.reset(log.X[0])
    times = np.empty(steps)
    for i in range(steps):
        q, v, t = log.q[i], log.v[i], log.t[i]
        start = time.perf_counter()
        kin = robot.kinematics(q, v)
        cmd = ctrl.command(kin.task.state, reference(t))
        result = alloc.allocate(cmd.force, kin)
        ctrl.observe_applied(result.applied_force)
        times[i] = time.perf_counter() - start
    return float(np.median(times) * 1e6)


def scenario_seconds(controller: str, repeats: int) -> float:
    """Median wall time of one 10 s paper-fig4 run [s]."""
    s = load_scenario("paper-fig4")
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(s, controller)
        walls.append(time.perf_counter() - start)
    return statistics.median(walls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"python {platform.python_version()}, {platform.machine()}, "
          f"median of {args.repeats} runs")
    print(f"{'controller':10s} {'step [us]':>10s} {'10 s run [s]':>13s} {'real-time x':>12s}")
    for name in ("pd", "l1pd"):
        step = statistics.median(control_step_us(name) for _ in range(args.repeats))
        wall = scenario_seconds(name, args.repeats)
        print(f"{name:10s} {step:10.1f} {wall:13.2f} {10.0 / wall:12.1f}")


if __name__ == "__main__":
    main()

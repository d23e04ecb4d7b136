"""One 10 s paper run against the tight Python floor, and each allocator against jt.

    python benchmarks/bench_control.py [--repeats 7]

Runs ``paper-fig4`` (10,000 control ticks at 1 kHz, RK4 plant at 2 kHz) through
:func:`scenarios.runner.simulate`, and the tight loop of ``benchmarks/floor.py`` (the same
Pinocchio calls with preallocated buffers and nothing else; it reproduces simulate's
trajectory, which is checked first). All variants run interleaved in one process, repeat
after repeat, so that a slow phase of the machine hits all of them; the table gives the
median wall time and two ratios, each the median over the repeats of the ratio within one
repeat:

* ``/ floor``: our run over the floor loop of the same controller (1.0 = no overhead);
* ``/ l1pd``: an allocator's run over the same controller with jt (the cost of the QP);
  ``qp_force`` runs compiled where the extension is built, and again on its Python
  reference path.

A last column gives the median control step (kinematics + controller + allocation,
the plant excluded) along the run [us].
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from floor import check_against, floor_run  # noqa: E402

from scenarios import (
    build,  # noqa: E402
    models,  # noqa: E402
)
from scenarios.build import load_scenario  # noqa: E402
from scenarios.runner import simulate  # noqa: E402
from scenarios.validation import split_controller_spec  # noqa: E402
from wbc.qp.fixed_base import QPForceAllocator  # noqa: E402

PYTHON_QP_FORCE = "l1pd@qp_force, Python path"


def run_spec(s, label: str):
    """``simulate`` of the run ``label`` (PYTHON_QP_FORCE: compiled qp_force off)."""
    QPForceAllocator.compiled = label != PYTHON_QP_FORCE
    try:
        return simulate(s, label.split(",")[0])
    finally:
        QPForceAllocator.compiled = True


RUNS = ("pd", "l1pd", "l1pd@qp_force", PYTHON_QP_FORCE, "l1pd@qp_dynamics")
"""The runs timed; PYTHON_QP_FORCE is ``l1pd@qp_force`` on its Python reference path."""


def control_step_us(s, label: str, log, ticks: int = 3000) -> float:
    """Median time of kinematics + controller + allocation along ``log`` [us]."""
    name, allocator_name = split_controller_spec(label.split(",")[0])
    QPForceAllocator.compiled = label != PYTHON_QP_FORCE
    robot = models.controller_robot(s)
    ctrl = build.task_controller(name, s)
    alloc = build.allocator(s, allocator_name)
    alloc.reset(robot)
    reference = build.command(s, robot.kinematics(log.q[0], log.v[0]).task.position)
    ctrl.reset(log.X[0])
    times = np.empty(ticks)
    for i in range(ticks):
        ref = reference(log.t[i])
        start = time.perf_counter()
        kin = robot.kinematics(log.q[i], log.v[i])
        cmd = ctrl.command(kin.task.state, ref)
        result = alloc.allocate(cmd.force, kin)
        ctrl.observe_applied(result.applied_force)
        times[i] = time.perf_counter() - start
    QPForceAllocator.compiled = True
    return float(np.median(times) * 1e6)


def paired_ratio(runs: list[float], baselines: list[float]) -> float:
    """The median over the repeats of each run's wall time over its baseline's in the same
    repeat: a slow minute of the machine hits both sides of a ratio."""
    return statistics.median(a / b for a, b in zip(runs, baselines, strict=True))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    s = load_scenario("paper-fig4")
    for name in ("pd", "l1pd"):
        check_against(s, name, simulate(s, name))
    walls: dict[str, list[float]] = {}
    for _ in range(args.repeats):
        for spec in RUNS:
            if spec in ("pd", "l1pd"):
                start = time.perf_counter()
                floor_run(s, spec)
                walls.setdefault(f"floor {spec}", []).append(time.perf_counter() - start)
            start = time.perf_counter()
            run_spec(s, spec)
            walls.setdefault(spec, []).append(time.perf_counter() - start)
    median = {k: statistics.median(v) for k, v in walls.items()}
    print(f"paper-fig4, 10 s; python {platform.python_version()}, {platform.machine()}; "
          f"median of {args.repeats} interleaved runs")
    print("| run | 10 s run [s] | / floor | / l1pd | control step [us] |")
    print("|---|---|---|---|---|")
    for spec in ("floor pd", "floor l1pd", *RUNS):
        floor = median.get(f"floor {spec}")
        vs_floor = (f"{paired_ratio(walls[spec], walls[f'floor {spec}']):.2f}" if floor
                    else "")
        vs_l1pd = f"{paired_ratio(walls[spec], walls['l1pd']):.2f}" if "@" in spec else ""
        step = "" if spec.startswith("floor") else \
            f"{control_step_us(s, spec, run_spec(s, spec)):.1f}"
        print(f"| {spec} | {median[spec]:.3f} | {vs_floor} | {vs_l1pd} | {step} |")


if __name__ == "__main__":
    main()

"""Time per allocation step: persistent proxsuite vs one-shot qpsolvers backends.

Run:  PYTHONPATH=. python benchmarks/bench_qp.py [--ticks 4000] [--repeats 1]

The trajectory is recorded once: the paper's ramp (hold 1 s, then (+0.20, +0.05) m over
2 s) tracked by Cartesian PD + J^T F on the planar arm carrying 10 kg, at 1 kHz. Every
allocator then replays the same (q, v, F) sequence with the controller's model (5 kg).
Two limit settings: none, and 85 % of the peak |J^T F| per joint (binds on the ramp).

Columns: median / p99 wall time of ``allocate`` [us] (QP assembly + solve + checks, the
kinematics excluded), median / p99 of the backend call alone (``solve_time_s``) [us],
median iterations (-1: not reported), share of saturated ticks, fallbacks.

The backends are compared on the Python allocator with every tick sent to the backend
(``shortcuts`` and ``compiled`` off). The last rows time ``qp_force`` as a run uses it:
the exact shortcut first (ProxSuite only where a limit binds), compiled where the
extension is built.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from robots.planar_arm import PlanarArmParams, configuration, planar_arm
from robots.plant import Plant
from wbc.qp import available_solvers, make_qp_allocator
from wbc.task_space import CartesianPD, Reference

K_PD = np.array([[1000.0, 100.0, 0.0, 0.0], [0.0, 0.0, 1000.0, 100.0]])
SOLVERS = ["proxsuite", "qpsolvers:daqp", "qpsolvers:quadprog", "qpsolvers:proxqp",
           "qpsolvers:osqp"]


def record(ticks: int, dt: float = 1e-3) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(q, v, F) per tick of a PD + J^T run along the paper's ramp, 10 kg object."""
    plant = Plant(planar_arm(PlanarArmParams(object_mass=10.0)),
                  configuration(0.0, np.deg2rad(30.0)))
    model = planar_arm()
    pd = CartesianPD(K_PD)
    start = model.kinematics(plant.state.q, plant.state.v).task.position
    delta = np.array([0.20, 0.05])
    out = []
    for i in range(ticks):
        t = i * dt
        s = np.clip((t - 1.0) / 2.0, 0.0, 1.0)
        ref = Reference(start + s * delta, delta / 2.0 if 0.0 < s < 1.0 else np.zeros(2))
        q, v = plant.state.q.copy(), plant.state.v.copy()
        kin = model.kinematics(q, v)
        force = pd.command(kin.task.state, ref).force
        out.append((q, v, force))
        plant.step(kin.task.jacobian.T @ force, dt)
    return out


def bench(name: str, solver: str, limit: np.ndarray | None, ticks, repeats: int,
          as_run: bool = False) -> dict:
    """Time ``name`` with ``solver`` over ``ticks``; ``as_run``: with its default shortcut
    and compiled path, else every tick through the Python allocator and the backend."""
    robot = planar_arm()
    allocator = make_qp_allocator(name, effort_limit=limit, solver=solver)
    if not as_run:
        allocator.shortcuts = False
        allocator.compiled = False
    wall, backend, iters = [], [], []
    saturated = fallbacks = 0
    for _ in range(repeats):
        allocator.reset(robot)
        for q, v, force in ticks:
            kin = robot.kinematics(q, v)  # one pass per tick, outside the timed call
            _ = kin.task
            start = time.perf_counter()
            result = allocator.allocate(force, kin)
            wall.append(time.perf_counter() - start)
            backend.append(result.info["solve_time_s"])
            iters.append(result.info["iterations"])
            saturated += result.saturated
            fallbacks += result.info["fallback"]
    wall_us, backend_us = np.array(wall) * 1e6, np.array(backend) * 1e6
    if as_run:
        native = getattr(allocator, "native", None)
        solver = f"{solver}, shortcut{', compiled' if native is not None else ''}"
    return {"allocator": name, "solver": solver, "limits": "none" if limit is None else "85%",
            "med": np.median(wall_us), "p99": np.percentile(wall_us, 99),
            "solve_med": np.median(backend_us), "solve_p99": np.percentile(backend_us, 99),
            "iters": np.median(iters), "sat": saturated / len(wall), "fallbacks": fallbacks}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=4000)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    warnings.filterwarnings("ignore")  # qpsolvers/osqp deprecation chatter
    ticks = record(args.ticks)
    peak = np.max([np.abs(planar_arm().kinematics(q, v).task.jacobian.T @ f) for q, v, f in ticks],
                  axis=0)
    limit = 0.85 * peak
    print(f"{args.ticks} ticks x {args.repeats}; effort limit (85% of peak) = "
          f"[{limit[0]:.1f} N, {limit[1]:.1f} N m]\n")
    header = ("| allocator | solver | limits | allocate med [us] | allocate p99 [us] "
              "| solve med [us] | solve p99 [us] | iters med | saturated | fallbacks |")
    print(header)
    print("|" + "---|" * 10)
    solvers = [s for s in SOLVERS if s in available_solvers()]
    runs = [(name, lim, solver, False) for name in ("qp_force", "qp_dynamics")
            for lim in (None, limit) for solver in solvers]
    runs += [("qp_force", lim, "proxsuite", True) for lim in (None, limit)]
    for name, lim, solver, as_run in runs:
        r = bench(name, solver, lim, ticks, args.repeats, as_run)
        print(f"| {r['allocator']} | {r['solver']} | {r['limits']} | {r['med']:.1f} "
              f"| {r['p99']:.1f} | {r['solve_med']:.1f} | {r['solve_p99']:.1f} "
              f"| {r['iters']:.0f} | {r['sat']:.1%} | {r['fallbacks']} |", flush=True)


if __name__ == "__main__":
    main()

"""One whole control tick of the B1 + Z1 (and the Z1 rail), split into phases.

    python benchmarks/bench_wbc.py [--ticks 3000] [--repeats 3] [--json FILE]

A tick is what runs at 1 kHz on the robot: state in -> one Pinocchio kinematics pass
(:class:`robots.kinematics.Kinematics`) -> the L1 + PD task controller -> the ``qp_wbc``
allocator (per-tick quantities: M, h, the paper-mapping target and the consistent
references; QP assembly; the ProxSuite solve) -> efforts out. States are replayed from a
real closed-loop run of ``b1z1-reach`` (and ``z1-rail-reach``) through the ramp, and of
``b1z1-walk-carry`` from its start (the walking tick: gait, the MPC force plan every
25 ms, the tool's and the trunk's L1 loops, the QP with switching contacts), so the warm
starts and active sets are those of a run. Times are per tick [us]; the table gives the
median and the 99th percentile of each phase over ``--ticks`` ticks, the median over
``--repeats`` repeats, and each phase's share of the median tick. The last row is the
tick's compiled calls, timed in the same loop: Pinocchio's kinematics pass, CRBA and RNEA
at the tick's state plus the tick's own solve phase (ProxSuite's update + solve on a ``qp``
tick; since the exact shortcuts (:mod:`wbc.qp.shortcuts`) most ticks solve no QP, and the
phase is then the shortcut's check: standing, every tick). It is what the tick spends in
compiled code it cannot skip today, not a bound on a compiled tick (docs/performance.md).
The ticks per solve path are printed under each table. BLAS runs on one thread, as in a run.

``--json FILE`` writes ``{"standing": {"median_us", "p99_us"}, "walking": {...},
"floor_us": {"standing", "walking"}, "phases": {...}, "paths": {...}, "mpc_us":
{"walking": {"solve_median", "solve_p99", "wait_median", "wait_p99"}}}`` for the
``b1z1-reach`` (standing) and ``b1z1-walk-carry`` (walking) replays.
"""

from __future__ import annotations

import argparse
import collections
import json
import platform
import statistics
import time

import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_limits

from scenarios.build import load_scenario
from scenarios.replay import replay

PHASES = ("kinematics", "controller", "prepare", "assembly", "solve", "rest", "tick")
MPC = "MPC solve"
"""Plans of the stance forces (walking with ``[gait.mpc]``): the convex MPC's assembly +
solve, in the worker process since ``gait.mpc.latency`` (with latency 0, part of
``prepare`` on the ticks that replan)."""
WAIT = "MPC wait"
"""How long a tick a plan arrived at waited for it (0 when the worker was done)."""
FLOOR = "compiled calls"
"""The compiled work a tick cannot avoid: Pinocchio's kinematics pass, CRBA and RNEA at
the tick's state, plus ProxSuite's update + solve of the tick's QP (the ``solve`` phase)."""


def tick_phases(scenario: str, ticks: int, offset: int = 1000) -> dict[str, np.ndarray]:
    """Per-tick phase times [us] replaying ``ticks`` states of a closed-loop run from
    tick ``offset`` on."""
    run = replay(load_scenario(scenario, [f"duration={(ticks + offset) / 1000 + 0.01}"]))
    log, robot, ctrl, alloc, reference = (run.log, run.robot, run.controller, run.allocator,
                                          run.reference)
    out = {name: np.empty(ticks) for name in (*PHASES, FLOOR)}
    planner = getattr(alloc, "force_planner", None)
    mpc_times: list[float] = []
    waits: list[float] = []
    paths: collections.Counter[str] = collections.Counter()
    model, data = robot.model, robot.model.createData()
    for i in range(ticks):
        k = offset + i
        q, v, t = log.q[k], log.v[k], log.t[k]
        start = time.perf_counter()
        kin = robot.kinematics(q, v, t)
        task = kin.task
        after_kin = time.perf_counter()
        cmd = ctrl.command(task.state, reference(t))
        after_ctrl = time.perf_counter()
        result = alloc.allocate(cmd.force, kin)
        ctrl.observe_applied(result.applied_force)
        end = time.perf_counter()
        info = result.info
        paths[info.get("path", "qp")] += 1
        out["kinematics"][i] = after_kin - start
        out["controller"][i] = after_ctrl - after_kin
        out["prepare"][i] = info["prepare_time_s"]
        out["assembly"][i] = info["build_time_s"]
        out["solve"][i] = info["solve_time_s"]
        out["tick"][i] = end - start
        if planner is not None and planner.last_solve_time_s > 0.0:  # a plan arrived
            mpc_times.append(planner.last_solve_time_s)
            waits.append(planner.last_wait_time_s)
        out["rest"][i] = (end - after_ctrl) - info["prepare_time_s"] - info["build_time_s"] \
            - info["solve_time_s"]
        start = time.perf_counter()
        pin.forwardKinematics(model, data, q, v, robot.zero_v)
        pin.computeJointJacobians(model, data)
        pin.crba(model, data, q)
        pin.nonLinearEffects(model, data, q, v)
        out[FLOOR][i] = time.perf_counter() - start + info["solve_time_s"]
    result = {name: 1e6 * values for name, values in out.items()}
    if mpc_times:
        result[MPC] = 1e6 * np.array(mpc_times)
        result[WAIT] = 1e6 * np.array(waits)
    result["paths"] = dict(paths)  # type: ignore[assignment]
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", metavar="FILE", help="also write the summary as JSON")
    args = parser.parse_args()
    with threadpool_limits(limits=1, user_api="blas"):
        summary = run(args)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(summary, handle, indent=2)


def run(args: argparse.Namespace) -> dict:
    """Print the tables; return the JSON summary."""
    summary: dict = {"phases": {}, "paths": {}, "floor_us": {}, "mpc_us": {}}
    keys = {"b1z1-reach": "standing", "b1z1-walk-carry": "walking"}
    print(f"python {platform.python_version()}, {platform.machine()}, {args.ticks} ticks, "
          f"median of {args.repeats} repeats; times per tick [us]")
    for scenario, offset in (("b1z1-reach", 1000), ("z1-rail-reach", 1000),
                             ("b1z1-walk-carry", 0)):
        runs = [tick_phases(scenario, args.ticks, offset) for _ in range(args.repeats)]
        print(f"\n{scenario}")
        print(f"{'phase':12s} {'median':>8s} {'p99':>8s} {'share':>7s}")
        tick = statistics.median(float(np.median(r["tick"])) for r in runs)
        for name in PHASES:
            median = statistics.median(float(np.median(r[name])) for r in runs)
            p99 = statistics.median(float(np.percentile(r[name], 99)) for r in runs)
            print(f"{name:12s} {median:8.1f} {p99:8.1f} {100 * median / tick:6.0f}%")
        if MPC in runs[0]:
            solves = np.concatenate([r[MPC] for r in runs])
            waits = np.concatenate([r[WAIT] for r in runs])
            print(f"{MPC:12s} {np.median(solves):8.1f} {np.percentile(solves, 99):8.1f} "
                  f"{len(solves) // len(runs)} solves in {args.ticks} ticks")
            print(f"{WAIT:12s} {np.median(waits):8.1f} {np.percentile(waits, 99):8.1f} "
                  "on the ticks a plan arrived at (part of prepare)")
        floor = statistics.median(float(np.median(r[FLOOR])) for r in runs)
        print(f"{FLOOR:12s} {floor:8.1f} {'':8s} tick = {tick / floor:.2f}x these")
        paths = runs[0]["paths"]
        print("paths: " + ", ".join(f"{k} {v}" for k, v in sorted(paths.items())))
        key = keys.get(scenario)
        if key is not None:
            p99 = statistics.median(float(np.percentile(r["tick"], 99)) for r in runs)
            summary[key] = {"median_us": tick, "p99_us": p99}
            summary["floor_us"][key] = floor
            summary["phases"][key] = {
                name: statistics.median(float(np.median(r[name])) for r in runs)
                for name in PHASES}
            summary["paths"][key] = paths
            if MPC in runs[0]:
                solves = np.concatenate([r[MPC] for r in runs])
                waits = np.concatenate([r[WAIT] for r in runs])
                summary["mpc_us"][key] = {
                    "solve_median": float(np.median(solves)),
                    "solve_p99": float(np.percentile(solves, 99)),
                    "wait_median": float(np.median(waits)),
                    "wait_p99": float(np.percentile(waits, 99))}
    return summary


if __name__ == "__main__":
    main()

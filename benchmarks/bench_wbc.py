"""One whole control tick of the B1 + Z1 (and the Z1 rail), split into phases.

    python benchmarks/bench_wbc.py [--ticks 3000] [--repeats 3] [--path both] [--json FILE]

A tick is what runs at 1 kHz on the robot: state in -> one Pinocchio kinematics pass
(:class:`robots.kinematics.Kinematics`) -> the L1 + PD task controller -> the ``qp_wbc``
allocator (per-tick quantities: M, h, the legged plan, the tick's arrays; then the seam:
the paper-mapping target, the consistent references, the reference check or the QP's
assembly; the solve) -> efforts out. States are replayed from a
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

``--path`` times the compiled tick (``_l1wbc_tick``: the Pinocchio pass of the
controller's model, the L1 steps, and ``qp_wbc``'s allocate in one call,
:mod:`wbc.wholebody.compiled_allocate`), the layered compiled tick (the same compiled
calls one by one: ``WholeBodyAllocator.fused = False``), the Python reference (Pinocchio's
Python calls, the numpy L1 steps and the numpy seam), or both = compiled and python (the
default where the extension is built), repeats interleaved in one process.

``--json FILE`` writes ``{"standing": {"median_us", "p99_us"}, "walking": {...},
"floor_us": {"standing", "walking"}, "phases": {...}, "paths": {...}, "mpc_us":
{"walking": {"solve_median", "solve_p99", "wait_median", "wait_p99"}}}`` for the
``b1z1-reach`` (standing) and ``b1z1-walk-carry`` (walking) replays, for the first path
timed (compiled where built), and the same per path under ``"by_path": {"compiled",
"python"}``, with ``"paced"``.

``--pace`` starts each tick at its slot of the control period on the wall clock (1 ms for
these scenarios), as a robot's fixed-rate loop does; by default the ticks run back to back.
Back to back, a replay runs 3-5x faster than real time, so the force MPC's worker, whose
plan is due ``gait.mpc.latency`` ticks after its state (5), has 1-2 ms of wall time instead
of the 5 ms it has on a robot, and the ticks it is late for wait: the walking p99 then
measures the replay's speed more than the tick. The tick's own work is the same either way.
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

from l1.controller import L1AdaptiveController
from scenarios.build import load_scenario
from scenarios.replay import replay
from wbc.wholebody import native
from wbc.wholebody.allocator import WholeBodyAllocator

PHASES = ("kinematics", "controller", "prepare", "seam", "solve", "rest", "tick",
          "after tick", "cycle")
"""``prepare``: M, h, the legged plan and the tick's arrays; ``seam``: a_des, the
references, the reference check and the QP's assembly (the seam's call but its solve);
``solve``: the KKT solve or ProxSuite; ``rest``: the checks, efforts, applied force and the
trunk loop's feedback; ``tick``: all of those, state in to efforts out. ``after tick``:
the allocator's ``after_tick()``, once the efforts are out (walking: the force MPC's
problem built and sent on the ticks one fell due); ``cycle``: tick + after tick, what a
control period must hold."""
MPC = "MPC solve"
"""Plans of the stance forces (walking with ``[gait.mpc]``): the convex MPC's assembly +
solve, in the worker process since ``gait.mpc.latency`` (with latency 0, part of
``prepare`` on the ticks that replan)."""
WAIT = "MPC wait"
"""How long a tick a plan arrived at waited for it (0 when the worker was done)."""
FLOOR = "compiled calls"
"""The compiled work a tick cannot avoid: Pinocchio's kinematics pass, CRBA and RNEA at
the tick's state, plus ProxSuite's update + solve of the tick's QP (the ``solve`` phase)."""


def tick_phases(scenario: str, ticks: int, offset: int = 1000,
                path: str = "compiled", pace: bool = False) -> dict[str, np.ndarray]:
    """Per-tick phase times [us] replaying ``ticks`` states of a closed-loop run from
    tick ``offset`` on, the seam on ``path`` (``compiled`` or ``python``); ``pace``: each
    tick starts at its control period's wall-clock slot (:func:`_wait_for`)."""
    compiled = path in ("compiled", "layered")
    WholeBodyAllocator.compiled = L1AdaptiveController.compiled = compiled
    WholeBodyAllocator.fused = path == "compiled"
    try:
        return _tick_phases(scenario, ticks, offset, compiled, pace)
    finally:
        WholeBodyAllocator.compiled = L1AdaptiveController.compiled = True
        WholeBodyAllocator.fused = True


def _wait_for(slot: float) -> None:
    """Return at ``slot`` (perf_counter seconds): sleep to within 0.3 ms of it, then spin,
    as a robot's fixed-rate loop waits for its next period (a late tick starts at once)."""
    while slot - time.perf_counter() > 3e-4:
        time.sleep(1e-4)
    while time.perf_counter() < slot:
        pass


def _tick_phases(scenario: str, ticks: int, offset: int,
                 compiled: bool, pace: bool = False) -> dict[str, np.ndarray]:
    run = replay(load_scenario(scenario, [f"duration={(ticks + offset) / 1000 + 0.01}"]))
    run.robot.compiled_kinematics = compiled  # the python path: Pinocchio's Python calls too
    log, robot, ctrl, alloc, reference = (run.log, run.robot, run.controller, run.allocator,
                                          run.reference)
    out = {name: np.empty(ticks) for name in (*PHASES, FLOOR)}
    planner = getattr(alloc, "force_planner", None)
    mpc_times: list[float] = []
    waits: list[float] = []
    paths: collections.Counter[str] = collections.Counter()
    model, data = robot.model, robot.model.createData()
    period = float(log.t[offset + 1] - log.t[offset])
    origin = time.perf_counter()
    for i in range(ticks):
        k = offset + i
        q, v, t = log.q[k], log.v[k], log.t[k]
        if pace:
            _wait_for(origin + i * period)
        start = time.perf_counter()
        kin = robot.kinematics(q, v, t)
        task = kin.task
        after_kin = time.perf_counter()
        cmd = ctrl.command(task.state, reference(t))
        after_ctrl = time.perf_counter()
        result = alloc.allocate(cmd.force, kin)
        ctrl.observe_applied(result.applied_force)
        end = time.perf_counter()
        after_tick = getattr(alloc, "after_tick", None)
        if after_tick is not None:
            after_tick()
        out["after tick"][i] = time.perf_counter() - end
        out["cycle"][i] = time.perf_counter() - start
        info = result.info
        paths[info.get("path", "qp")] += 1
        out["kinematics"][i] = after_kin - start
        out["controller"][i] = after_ctrl - after_kin
        out["prepare"][i] = info["prepare_time_s"]
        out["seam"][i] = info["build_time_s"]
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
    parser.add_argument("--path", choices=("both", "compiled", "layered", "python"),
                        default="both",
                        help="the tick's implementation(s) to time: compiled (qp_wbc's "
                        "allocate in one call), layered (the compiled calls one by one), "
                        "python, or both = compiled and python (default)")
    parser.add_argument("--json", metavar="FILE", help="also write the summary as JSON")
    parser.add_argument("--pace", action="store_true",
                        help="start each tick at its control period's wall-clock slot, as a "
                        "robot's fixed-rate loop does (the MPC worker then has its latency's "
                        "L periods of wall time); default: ticks back to back")
    args = parser.parse_args()
    if args.path != "python" and native.extension() is None:
        print(f"the compiled tick is not available: {native.active_path()}")
        if args.path in ("compiled", "layered"):
            raise SystemExit(2)
        args.path = "python"
    with threadpool_limits(limits=1, user_api="blas"):
        summary = run(args)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(summary, handle, indent=2)


def run(args: argparse.Namespace) -> dict:
    """Print the tables; return the JSON summary."""
    paths = ("compiled", "python") if args.path == "both" else (args.path,)
    by_path: dict = {path: {"phases": {}, "paths": {}, "floor_us": {}, "mpc_us": {}}
                     for path in paths}
    print(f"python {platform.python_version()}, {platform.machine()}, {args.ticks} ticks, "
          f"median of {args.repeats} repeats, "
          f"{'paced at the control period' if args.pace else 'back to back'}; "
          f"times per tick [us]; seam: "
          f"{native.active_path() if 'compiled' in paths else 'python'}")
    for scenario, offset in (("b1z1-reach", 1000), ("z1-rail-reach", 1000),
                             ("b1z1-walk-carry", 0)):
        runs: dict[str, list] = {path: [] for path in paths}
        for _ in range(args.repeats):  # the paths interleaved
            for path in paths:
                runs[path].append(tick_phases(scenario, args.ticks, offset, path, args.pace))
        print(f"\n{scenario}")
        print(f"{'phase':14s}" + "".join(f" {path + ' median':>16s} {'p99':>8s} {'share':>6s}"
                                         for path in paths))
        for name in (*PHASES, FLOOR):
            row = f"{name:14s}"
            for path in paths:
                tick = _median(runs[path], "tick")
                median, p99 = _median(runs[path], name), _p99(runs[path], name)
                row += f" {median:16.1f} {p99:8.1f} {100 * median / tick:5.0f}%"
            print(row)
        for path in paths:
            rs = runs[path]
            if MPC in rs[0]:
                solves = np.concatenate([r[MPC] for r in rs])
                waits = np.concatenate([r[WAIT] for r in rs])
                print(f"{path}: {MPC} {np.median(solves):.1f} (p99 "
                      f"{np.percentile(solves, 99):.1f}), {len(solves) // len(rs)} solves in "
                      f"{args.ticks} ticks; {WAIT} {np.median(waits):.1f} (p99 "
                      f"{np.percentile(waits, 99):.1f}) on the ticks a plan arrived at")
            print(f"{path}: paths " + ", ".join(f"{k} {v}"
                                                for k, v in sorted(rs[0]["paths"].items())))
            key = {"b1z1-reach": "standing", "b1z1-walk-carry": "walking"}.get(scenario)
            if key is not None:
                _summarize(by_path[path], key, rs)
    if "compiled" in paths and "python" in paths:
        for key in ("standing", "walking"):
            ratio = by_path["python"][key]["median_us"] / by_path["compiled"][key]["median_us"]
            print(f"{key}: the compiled tick is {ratio:.2f}x faster (median)")
    return {**by_path[paths[0]], "by_path": by_path, "paced": bool(args.pace)}


def _median(runs: list, name: str) -> float:
    return statistics.median(float(np.median(r[name])) for r in runs)


def _p99(runs: list, name: str) -> float:
    return statistics.median(float(np.percentile(r[name], 99)) for r in runs)


def _summarize(summary: dict, key: str, runs: list) -> None:
    summary[key] = {"median_us": _median(runs, "tick"), "p99_us": _p99(runs, "tick"),
                    "cycle_median_us": _median(runs, "cycle"),
                    "cycle_p99_us": _p99(runs, "cycle")}
    summary["floor_us"][key] = _median(runs, FLOOR)
    summary["phases"][key] = {name: _median(runs, name) for name in PHASES}
    summary["paths"][key] = runs[0]["paths"]
    if MPC in runs[0]:
        solves = np.concatenate([r[MPC] for r in runs])
        waits = np.concatenate([r[WAIT] for r in runs])
        summary["mpc_us"][key] = {
            "solve_median": float(np.median(solves)),
            "solve_p99": float(np.percentile(solves, 99)),
            "wait_median": float(np.median(waits)), "wait_p99": float(np.percentile(waits, 99))}


if __name__ == "__main__":
    main()

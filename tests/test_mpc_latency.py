"""The force MPC off the tick (wbc.legged.mpc_worker): a plan computed from the state of
tick k serves from tick k + L, in a worker process or inline with the same numbers, and
the worker dies with its parent."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from robots.errors import ConfigError
from wbc.legged.mpc import MPCSettings
from wbc.legged.mpc_worker import InlineSolver, WorkerSolver, make_plan_solver

DT = 0.001  # b1z1-walk's control period [s]


def _planner(*overrides: str):
    """b1z1-walk's force planner (l1pd) and the kinematics at its start pose."""
    from scenarios import build, models
    from scenarios.build import load_scenario

    s = load_scenario("b1z1-walk", overrides)
    robot = models.controller_robot(s)
    alloc = build.allocator(s, controller="l1pd")
    alloc.reset(robot)
    kin = robot.kinematics(models.initial_configuration(s), np.zeros(robot.model.nv), 0.0)
    alloc.allocate(np.zeros(3), kin)  # the first tick sets the trunk reference up
    alloc.after_tick()  # (its problem sent, as the runner does once the efforts are out)
    planner = alloc.force_planner
    planner.defer_submission = False  # driven directly below: each problem sent at once
    return planner, alloc.legged.tracker.references, kin


@pytest.mark.parametrize("worker", ["true", "false"])
def test_a_plan_serves_from_latency_ticks_after_the_state_it_is_computed_from(
        worker: str) -> None:
    lagged, reference, kin = _planner("gait.mpc.latency=5", f"gait.mpc.worker={worker}")
    assert isinstance(lagged.solver, WorkerSolver if worker == "true" else InlineSolver)
    at_once, reference0, kin0 = _planner("gait.mpc.latency=0", "gait.mpc.worker=false")
    expected = at_once.forces(kin0, 0.002, np.ones(4, bool), reference0)
    stance = np.ones(4, bool)
    # the first tick submitted the plan of t = 0; ticks 1-4 have none
    for k in range(1, 5):
        assert lagged.forces(kin, k * DT, stance, reference) is None
        assert lagged.solves == 0
    got = lagged.forces(kin, 5 * DT, stance, reference)
    assert lagged.solves == 1 and lagged.plan is not None
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)  # the same plan of t = 0
    assert got.reshape(4, 3)[:, 2].sum() > 500.0  # it carries the robot


def test_a_stance_change_is_planned_late_and_the_least_norm_split_serves_meanwhile() -> None:
    planner, reference, kin = _planner("gait.mpc.latency=3", "gait.mpc.worker=false")
    stance = np.ones(4, bool)
    for k in range(1, 4):
        planner.forces(kin, k * DT, stance, reference)
    assert planner.solves == 1
    stance[1] = False  # FR lifts at tick 4: the plan made for four feet does not fit
    for k in range(4, 7):
        assert planner.forces(kin, k * DT, stance, reference) is None
    forces = planner.forces(kin, 7 * DT, stance, reference).reshape(4, 3)
    assert planner.solves == 2 and np.array_equal(forces[1], np.zeros(3))
    assert (forces[[0, 2, 3], 2] >= 10.0).all()  # the stance feet push (f_min = 10 N)


@pytest.mark.parametrize(("changes", "fragment"), [
    (("gait.mpc.latency=-1",), r"in \[0, 100\]"), (("gait.mpc.latency=2.5",), "integer"),
    (("gait.mpc.latency=25",), "must stay below gait.mpc.step"),
])
def test_a_latency_the_planner_cannot_keep_is_refused_naming_the_key(
        changes: tuple[str, ...], fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment) as error:
        _planner(*changes)
    assert error.value.key == "gait.mpc.latency"


def test_worker_and_inline_runs_give_the_same_efforts() -> None:
    from scenarios.build import load_scenario
    from scenarios.runner import simulate

    logs = {}
    for worker in ("true", "false"):
        s = load_scenario("b1z1-walk", ("duration=0.75", f"gait.mpc.worker={worker}"))
        logs[worker] = simulate(s, "l1pd")
    # the gait starts at 0.5 s: 250 ticks of trotting, a plan every 25 ms
    np.testing.assert_allclose(logs["true"].tau, logs["false"].tau, rtol=0, atol=1e-9)
    assert np.ptp(logs["true"].tau[600:], axis=0).max() > 10.0  # the legs did step


def _solver_type_in_child(queue) -> None:
    solver = make_plan_solver(MPCSettings(enabled=True), 4, np.zeros((4, 3)),
                              (np.zeros(3), np.ones(3)))
    queue.put(type(solver).__name__)


def test_a_process_multiprocessing_started_solves_inline() -> None:
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    child = context.Process(target=_solver_type_in_child, args=(queue,))
    child.start()
    assert queue.get(timeout=60) == "InlineSolver"
    child.join(timeout=30)


CHILD = """
import numpy as np, sys
from wbc.legged.mpc import MPCSettings
from wbc.legged.mpc_worker import WorkerSolver, _worker
settings = MPCSettings(enabled=True)
a = WorkerSolver(settings, 4, np.zeros((4, 3)), (np.zeros(3), np.ones(3)))
b = WorkerSolver(settings, 4, np.zeros((4, 3)), (np.zeros(3), np.ones(3)))
print(_worker().process.pid, flush=True)
sys.stdin.read()
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as stat:  # a zombie waits for its parent's reaper
        return stat.read().split()[2] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["exit", "SIGKILL"])
def test_one_worker_serves_the_interpreter_and_dies_with_it(how: str) -> None:
    parent = subprocess.Popen([sys.executable, "-c", CHILD], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    worker = int(parent.stdout.readline())  # two planners, one worker process
    assert _alive(worker)
    if how == "exit":
        parent.stdin.close()
    else:
        parent.send_signal(signal.SIGKILL)
    parent.wait(timeout=30)
    deadline = time.monotonic() + 10.0
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(worker)



def test_while_a_stance_change_is_planned_the_current_plans_step_for_it_serves() -> None:
    from wbc.legged.mpc import MPCPlan

    planner, reference, kin = _planner("gait.mpc.latency=3", "gait.mpc.worker=false")
    n = planner.settings.horizon
    schedule = np.ones((n, 4), bool)
    schedule[1:3, [1, 2]] = False  # the plan foresaw FR and RL lifting at its step 1
    forces = np.arange(n * 12, dtype=float).reshape(n, 4, 3) + 1.0
    planner._plan = MPCPlan(forces, schedule, np.zeros((n, 12)), True, "test", 0, 0.0)
    planner._plan_time, planner._plan_stance = 0.0, (True,) * 4
    lifted = np.array([True, False, False, True])
    planner._pending = (0.010, tuple(lifted))  # the plan for the new stance is on its way
    planner.solver.submit(planner._problem(kin.q, kin.v, planner.stepper.feet_now(kin), 0.010,
                                           reference, None))
    got = planner.forces(kin, 0.011, lifted, reference).reshape(4, 3)
    np.testing.assert_array_equal(got[[0, 3]], forces[1, [0, 3]])  # step 1, 2 ticks early
    np.testing.assert_array_equal(got[[1, 2]], 0.0)
    assert planner.solves == 0  # it is still on its way
    early = np.array([True, False, True, True])  # a stance the plan did not foresee
    assert planner.forces(kin, 0.012, early, reference) is None


def test_a_worker_that_ended_fails_the_next_tick_not_the_after_tick() -> None:
    """A problem the solver refuses once the efforts are out stays waiting: the next
    tick's allocate reports it and falls back, as a failure inside the tick did before."""
    from scenarios import build, models
    from scenarios.build import load_scenario
    from wbc.legged.mpc_worker import WorkerError

    s = load_scenario("b1z1-walk", ["gait.mpc.worker=false"])
    robot = models.controller_robot(s)
    alloc = build.allocator(s, controller="l1pd")
    alloc.reset(robot)
    kin = robot.kinematics(models.initial_configuration(s), np.zeros(robot.model.nv), 0.0)
    assert not alloc.allocate(np.zeros(3), kin).info["fallback"]  # a problem fell due

    class Ended:
        def submit(self, arguments):
            raise WorkerError("the MPC worker process (pid 0) has ended")

        def close(self):
            pass

    alloc.force_planner.solver = Ended()
    alloc.after_tick()  # no exception here
    kin = robot.kinematics(models.initial_configuration(s), np.zeros(robot.model.nv), DT)
    result = alloc.allocate(np.zeros(3), kin)
    assert result.info["fallback"] and "WorkerError" in result.info["status"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a worker process")
def test_a_killed_worker_says_so_at_every_submit() -> None:
    """Not "submit() while a plan is outstanding" at the second try: a refused problem
    leaves nothing outstanding."""
    import signal

    from wbc.legged.mpc import MPCSettings
    from wbc.legged.mpc_worker import WorkerError, _worker

    solver = WorkerSolver(MPCSettings(enabled=True), 4, np.zeros((4, 3)),
                          (np.zeros(3), np.ones(3)))
    process = _worker().process
    os.kill(process.pid, signal.SIGKILL)
    process.wait(timeout=10)
    for _ in range(2):
        with pytest.raises(WorkerError, match="has ended"):
            solver.submit(_problem_arguments())


def _problem_arguments() -> tuple:
    n, nf = 10, 4
    return (np.zeros(12), np.zeros((n, 12)), np.zeros((n, nf, 3)), np.ones((n, nf), bool),
            30.0, np.eye(3), None, 0.0, None, None)


def _sent_problems(how: str) -> list[tuple]:
    """The problems a 0.14 s b1z1-walk replay sends, ``how``: after_tick() once the
    efforts are out, the next tick's plan() first, or at once inside the tick."""
    from scenarios.build import load_scenario
    from scenarios.replay import replay

    run = replay(load_scenario("b1z1-walk", ["duration=0.14", "gait.mpc.worker=false",
                                              "gait.mpc.latency=5"]))
    planner = run.allocator.force_planner
    planner.defer_submission = how != "at once"
    sent: list[tuple] = []
    submit = planner.solver.submit
    planner.solver.submit = lambda args: (sent.append(args), submit(args))[1]
    for k in range(len(run.log.t)):
        kin = run.robot.kinematics(run.log.q[k], run.log.v[k], run.log.t[k])
        command = run.controller.command(kin.task.state, run.reference(run.log.t[k]))
        result = run.allocator.allocate(command.force, kin)
        run.controller.observe_applied(result.applied_force)
        if how == "after_tick":
            run.allocator.after_tick()
    return sent


def test_a_problem_is_the_same_however_it_is_sent() -> None:
    """The deferred problem is built from the state of the tick it fell due at: bit for
    bit the problem built inside that tick."""
    at_once = _sent_problems("at once")
    assert len(at_once) >= 5
    for how in ("after_tick", "next tick"):
        sent = _sent_problems(how)
        assert len(sent) == len(at_once)
        for a, b in zip(sent, at_once, strict=True):
            for x, y in zip(a, b, strict=True):
                assert (x is None and y is None) or np.array_equal(x, y)

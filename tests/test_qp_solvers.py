"""Backends: agreement, persistent warm start vs cold solves, failures, solver names."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from robots.kinematics import TaskKinematics
from robots.planar_arm import configuration, planar_arm
from tests.qp_helpers import random_states, state
from wbc.qp import ProxsuiteSolver, QPForceAllocator, available_solvers, make_qp_allocator
from wbc.qp.problem import DenseQP
from wbc.qp.solvers import make_solver
from wbc.registry import AllocatorSpecError, make_allocator

ROBOT = planar_arm()
LIMIT = np.array([40.0, 8.0])
BACKENDS = ["qpsolvers:daqp", "qpsolvers:quadprog", "qpsolvers:proxqp", "qpsolvers:osqp"]


@pytest.mark.parametrize("name", ["qp_force", "qp_dynamics"])
@pytest.mark.parametrize("solver", BACKENDS)
def test_backends_agree_with_proxsuite(name, solver) -> None:
    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed")
    reference = make_qp_allocator(name, effort_limit=LIMIT)
    other = make_qp_allocator(name, effort_limit=LIMIT, solver=solver)
    reference.reset(ROBOT)
    other.reset(ROBOT)
    for _q, _v, kin, force in random_states(ROBOT, 25, seed=2):
        a, b = reference.allocate(force, kin), other.allocate(force, kin)
        assert not a.info["fallback"] and not b.info["fallback"]
        np.testing.assert_allclose(a.tau, b.tau, atol=2e-4)
        assert a.info["objective"] == pytest.approx(b.info["objective"], rel=1e-4, abs=1e-4)


def trajectory(ticks: int = 400):
    """A smooth sweep of the arm with a command that saturates part of the time."""
    for i in range(ticks):
        t = i * 1e-3 * 5
        theta = 0.5 + 0.6 * np.sin(2 * np.pi * 0.3 * t)
        q = configuration(0.1 * np.sin(t), theta)
        v = np.array([0.1 * np.cos(t), 0.6 * 2 * np.pi * 0.3 * np.cos(2 * np.pi * 0.3 * t)])
        force = np.array([30.0 * np.sin(2 * t), 40.0 + 30.0 * np.sin(3 * t)])
        yield q, v, ROBOT.kinematics(q, v), force


@pytest.mark.parametrize("name", ["qp_force", "qp_dynamics"])
def test_persistent_warm_start_matches_cold_solves(name) -> None:
    warm = make_qp_allocator(name, effort_limit=LIMIT)
    cold = make_qp_allocator(name, effort_limit=LIMIT)
    warm.reset(ROBOT)
    cold.reset(ROBOT)
    cold.solver = ProxsuiteSolver(warm_start=False)
    saturated = 0
    for _q, _v, kin, force in trajectory():
        cold.solver.reset()  # a fresh init every tick
        a, b = warm.allocate(force, kin), cold.allocate(force, kin)
        assert not a.info["fallback"] and not b.info["fallback"]
        # eps_abs = 1e-6: warm starts may stop a few 1e-6 off an active bound
        np.testing.assert_allclose(a.tau, b.tau, atol=5e-5)
        saturated += a.saturated
    # one init, then update + warm start (in the compiled tick where qp_force runs one)
    native = getattr(warm, "native", None)
    assert (native or warm.solver).initializations == 1
    assert 50 < saturated < 350


def _box_qp(lower: float) -> DenseQP:
    """min |x - (1, 1)|^2 s.t. x_0 + x_1 = 1 and x >= lower (infeasible for lower > 0.5)."""
    qp = DenseQP.zeros(2, 1, 0)
    qp.H[:] = 2.0 * np.eye(2)
    qp.g[:] = -2.0
    qp.A[:] = 1.0
    qp.b[:] = 1.0
    qp.lb[:] = lower
    return qp


def test_a_failed_warm_start_is_retried_cold_once_and_a_true_failure_stands() -> None:
    solver = ProxsuiteSolver()
    assert solver.solve(_box_qp(0.0)).success
    failed = solver.solve(_box_qp(0.8))  # truly infeasible: the cold retry fails too
    assert not failed.success and solver.cold_retries == 1
    assert solver.initializations == 2  # the first tick and the cold retry
    recovered = solver.solve(_box_qp(0.2))  # after a failure: a cold start, no retry
    assert recovered.success and solver.cold_retries == 1
    np.testing.assert_allclose(recovered.x, [0.5, 0.5], atol=1e-6)


def test_a_warm_start_that_fails_is_answered_by_the_cold_retry_in_the_same_tick() -> None:
    """As at a touchdown: the warm-started attempt reports failure, the same QP solved from
    scratch succeeds, and the tick gets that solution (iterations of both counted)."""
    solver = ProxsuiteSolver()
    assert solver.solve(_box_qp(0.0)).success
    real = solver._solve
    attempts: list[bool] = []

    def warm_fails(qp, start):  # the warm attempt fails as ProxQP's false alarm would
        attempts.append(solver._solver is not None)
        result = real(qp, start)
        if len(attempts) == 1:
            solver.reset()
            result.success, result.status = False, "PROXQP_PRIMAL_INFEASIBLE"
        return result

    solver._solve = warm_fails
    result = solver.solve(_box_qp(0.2))
    assert attempts == [True, False]  # warm first, then cold
    assert result.success and solver.cold_retries == 1 and result.iterations >= 2
    np.testing.assert_allclose(result.x, [0.5, 0.5], atol=1e-6)


def test_nan_command_falls_back_to_a_finite_command(caplog) -> None:
    allocator = make_qp_allocator("qp_dynamics", effort_limit=LIMIT)
    allocator.reset(ROBOT)
    q, v, kin = state(ROBOT, 30.0)
    with caplog.at_level(logging.WARNING, logger="wbc.qp.allocators"):
        result = allocator.allocate(np.array([np.nan, 10.0]), kin)
    assert result.info["fallback"] and result.info["status"] == "non-finite input"
    np.testing.assert_array_equal(result.tau, np.zeros(2))
    assert allocator.failures == 1 and "QP failed" in caplog.text
    good = allocator.allocate(np.array([0.0, 10.0]), kin)
    assert not good.info["fallback"]


def test_solver_failure_falls_back_to_clipped_jt_and_recovers(caplog) -> None:
    allocator = QPForceAllocator(effort_limit=LIMIT)
    allocator.reset(ROBOT)
    allocator.solver = ProxsuiteSolver(max_iter=1)  # too few iterations for an active bound
    q, v, kin = state(ROBOT, 30.0)
    force = np.array([0.0, 100.0])
    with caplog.at_level(logging.WARNING, logger="wbc.qp.allocators"):
        result = allocator.allocate(force, kin)
    info = result.info
    assert info["fallback"] and info["status"] == "PROXQP_MAX_ITER_REACHED"
    assert set(info) >= {"status", "iterations", "solve_time_s", "objective", "fallback"}
    np.testing.assert_allclose(result.tau, np.clip(kin.task.jacobian.T @ force, -LIMIT, LIMIT))
    assert result.saturated and "PROXQP_MAX_ITER_REACHED" in caplog.text
    allocator.solver = ProxsuiteSolver()
    assert not allocator.allocate(force, kin).info["fallback"]


def test_exception_in_a_term_falls_back() -> None:
    allocator = make_qp_allocator("qp_force", effort_limit=LIMIT)
    allocator.reset(ROBOT)
    q, v, kin = state(ROBOT, 89.99999)  # J^T nearly singular is fine; make J J^T singular:
    task = kin.task
    kin._task = TaskKinematics(task.position, task.velocity, np.zeros((2, 2)),
                               task.bias_acceleration)  # a task Jacobian J with J J^T = 0
    result = allocator.allocate(np.array([1.0, 1.0]), kin)
    assert result.info["fallback"] and result.info["status"].startswith("exception")
    np.testing.assert_array_equal(result.tau, np.zeros(2))


def test_infeasible_qp_falls_back() -> None:
    """Joint limit demands more braking than the effort limit allows."""
    from robots.planar_arm import PlanarArmParams, build_planar_arm_model
    from robots.robot import Robot

    model = build_planar_arm_model(PlanarArmParams())
    model.upperPositionLimit = np.array([10.0, np.deg2rad(31.0)])
    model.lowerPositionLimit = np.array([-10.0, -np.pi])
    limited = Robot(model=model, ee_frame="ee", task_axes=(0, 2), base_joint="base_x")
    for solver in ("proxsuite", "qpsolvers:daqp"):
        allocator = make_qp_allocator("qp_dynamics", effort_limit=[50.0, 5.0], solver=solver)
        allocator.reset(limited)
        q, v, kin = state(limited, 30.0, 0.0, (0.0, 3.0))
        result = allocator.allocate(np.array([0.0, 10.0]), kin)
        assert result.info["fallback"], solver
        assert (np.abs(result.tau) <= [50.0, 5.0]).all()


def test_unknown_solver_lists_the_available_ones() -> None:
    with pytest.raises(AllocatorSpecError) as err:
        make_qp_allocator("qp_force", solver="qpsolvers:nosuch")
    assert err.value.field == "controller.qp_solver" and err.value.value == "qpsolvers:nosuch"
    for name in ("proxsuite", "qpsolvers:daqp", "qpsolvers:quadprog"):
        assert name in err.value.reason
    with pytest.raises(AllocatorSpecError, match="controller.qp_solver"):
        make_allocator("qp_dynamics", None, "cplex")
    with pytest.raises(AllocatorSpecError, match="controller.allocator"):
        make_qp_allocator("qp_magic")


def test_registry_builds_the_qp_allocators() -> None:
    for name, cls in (("qp_force", "QPForceAllocator"), ("qp_dynamics", "QPDynamicsAllocator")):
        allocator = make_allocator(name, LIMIT, "qpsolvers:daqp")
        assert type(allocator).__name__ == cls and allocator.solver.name == "qpsolvers:daqp"


def test_proxsuite_objective_is_the_formulations_task_cost() -> None:
    """ProxsuiteSolver reports ProxQP's objValue plus the QP's constant: it must equal
    DenseQP.objective (1/2 x^T H x + g^T x + constant) at the returned x, over a
    warm-started sequence of QPs with equalities, inequalities and a box, some active."""
    rng = np.random.default_rng(11)
    n, n_eq, n_in = 6, 2, 4
    solver = ProxsuiteSolver()
    root = rng.standard_normal((n, n))
    active = 0
    for _ in range(30):
        qp = DenseQP.zeros(n, n_eq, n_in)
        qp.H[:] = root @ root.T + np.eye(n) + 0.1 * np.diag(rng.random(n))
        qp.g[:] = 10.0 * rng.standard_normal(n)
        inside = rng.uniform(-0.5, 0.5, n)  # feasible by construction
        qp.A[:] = rng.standard_normal((n_eq, n))
        qp.b[:] = qp.A @ inside
        qp.C[:] = rng.standard_normal((n_in, n))
        qp.l[:], qp.u[:] = qp.C @ inside - 0.3, qp.C @ inside + 0.3
        qp.lb[:], qp.ub[:] = -2.0, 2.0
        qp.constant = 7.5
        result = solver.solve(qp)
        assert result.success
        active += int(np.any(np.abs(qp.C @ result.x - qp.u) < 1e-5)
                      or np.any(np.abs(qp.C @ result.x - qp.l) < 1e-5))
        expected = qp.objective(result.x)
        assert result.objective == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert active >= 10  # the solutions do sit on inequality bounds


def test_a_feasible_whole_body_qp_is_not_declared_infeasible() -> None:
    """A B1 + Z1 whole-body QP of the tick a foot touched down on a turn (36 variables,
    18 equalities, 34 inequalities): feasible (HiGHS finds a point), which ProxQP at its
    default infeasibility thresholds (1e-4) declared primal infeasible after 5 iterations,
    warm and cold. With the backend's thresholds it is solved, to its KKT conditions."""
    from scipy.optimize import linprog

    data = np.load(Path(__file__).parent / "data" / "wbc_qp_touchdown_on_a_turn.npz")
    qp = DenseQP(**{k: data[k] for k in ("H", "g", "A", "b", "C", "l", "u", "lb", "ub")})
    rows = np.vstack([qp.C, -qp.C])
    sides = np.concatenate([qp.u, -qp.l])
    finite = np.isfinite(sides)
    feasible = linprog(np.zeros(qp.n), A_ub=rows[finite], b_ub=sides[finite], A_eq=qp.A,
                       b_eq=qp.b, bounds=[(None if not np.isfinite(a) else a,
                                           None if not np.isfinite(b) else b)
                                          for a, b in zip(qp.lb, qp.ub, strict=True)],
                       method="highs")
    assert feasible.status == 0
    result = ProxsuiteSolver().solve(qp)
    assert result.success, result.status
    x = result.x
    np.testing.assert_allclose(qp.A @ x, qp.b, atol=1e-6)
    c_x = qp.C @ x
    assert (c_x <= qp.u + 1e-6).all() and (c_x >= qp.l - 1e-6).all()
    assert (x <= qp.ub + 1e-6).all() and (x >= qp.lb - 1e-6).all()
    # the optimum: an active-set solver's (H is positive definite: one minimizer)
    exact = make_solver("qpsolvers:daqp").solve(qp)
    assert exact.success
    np.testing.assert_allclose(x, exact.x, atol=1e-5 * (1.0 + np.abs(exact.x).max()))

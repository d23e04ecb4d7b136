"""The per-tick fast paths compute what the general code computes.

* ``qp_force``'s direct assembly (:mod:`wbc.qp.realized_force`) against the generic
  stacking of its three terms in a :class:`~wbc.qp.formulation.QPFormulation`;
* ``TaskKinematics.force_map`` (one Cholesky solve) against the least-squares solve it
  replaces, on the planar arm and on the Z1's 3 x 7 Jacobian;
* the plant's push with a constant joint rotation against the general path;
* the tight floor loop of ``benchmarks/floor.py`` against :func:`simulate` (the
  benchmark's ratio compares like with like).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robots.planar_arm import PlanarArmParams, configuration, planar_arm
from robots.plant import Plant
from scenarios.build import load_scenario
from scenarios.runner import simulate
from tests.qp_helpers import state
from wbc.allocation import force_from_efforts
from wbc.qp.formulation import QPFormulation
from wbc.qp.problem import TickContext
from wbc.qp.realized_force import RealizedForceQP
from wbc.qp.terms import BlockTargetTask, EffortBound, RealizedForceTask

ROBOT = planar_arm()


@settings(max_examples=60, deadline=None)
@given(theta=st.floats(-80.0, 80.0), fx=st.floats(-300.0, 300.0), fz=st.floats(-300.0, 300.0),
       weight=st.floats(0.1, 10.0), reg=st.floats(1e-6, 1e-2))
def test_realized_force_qp_equals_the_stacked_terms(theta, fx, fz, weight, reg) -> None:
    _, _, kin = state(ROBOT, theta, 0.1)
    selection, limit = np.eye(2), np.array([40.0, 8.0])
    direct = RealizedForceQP(selection, limit, reg, weight, 2)
    ctx = TickContext(robot=ROBOT, kin=kin, force=np.array([fx, fz]))
    ctx.extras["tau_jt"] = direct.efforts_for(ctx)
    np.testing.assert_array_equal(ctx.extras["tau_jt"], kin.task.jacobian.T @ ctx.force)
    layout = direct.layout
    stacked = QPFormulation(layout, [RealizedForceTask(layout, selection, 2, weight=weight),
                                     BlockTargetTask(layout, "tau", "tau_jt", reg)],
                            bounds=[EffortBound(layout, limit)])
    a, b = direct.build(ctx), stacked.build(ctx)
    scale = 1.0 + np.abs(b.H).max()
    np.testing.assert_allclose(a.H, b.H, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(a.g, b.g, rtol=1e-12, atol=1e-12 * (1.0 + np.abs(b.g).max()))
    assert a.constant == pytest.approx(b.constant, rel=1e-12, abs=1e-9)
    np.testing.assert_array_equal(a.lb, b.lb)
    np.testing.assert_array_equal(a.ub, b.ub)


def test_force_map_is_the_least_squares_force_of_the_efforts() -> None:
    from scenarios import models

    rng = np.random.default_rng(3)
    z1 = models.controller_robot(load_scenario("z1-rail-reach"))
    for robot in (ROBOT, z1):
        for _ in range(20):
            q = robot.model.referenceConfigurations["arm_up"] + 0.3 * rng.normal(
                size=robot.model.nq) if robot is z1 else configuration(0.1, rng.uniform(-1, 1))
            kin = robot.kinematics(q, np.zeros(robot.model.nv))
            tau = rng.normal(size=robot.model.nv) * 20.0
            np.testing.assert_allclose(kin.task.force_map() @ tau,
                                       force_from_efforts(kin.task.jacobian, tau),
                                       rtol=1e-10, atol=1e-10)


def test_a_singular_task_jacobian_is_refused() -> None:
    from robots.kinematics import TaskKinematics

    rank_one = np.array([[1.0, 0.5], [2.0, 1.0]])
    task = TaskKinematics(np.zeros(2), np.zeros(2), rank_one, np.zeros(2))
    with pytest.raises(np.linalg.LinAlgError, match="lost rank"):
        task.force_map()


def test_push_with_a_constant_base_rotation_matches_the_general_path() -> None:
    robot = planar_arm(PlanarArmParams(object_mass=3.0))
    push = lambda t: np.array([20.0 * np.sin(6.0 * t), 0.0, 5.0])  # noqa: E731
    fast = Plant(robot, configuration(0.0, 0.4), push=push)
    general = Plant(planar_arm(PlanarArmParams(object_mass=3.0)), configuration(0.0, 0.4),
                    push=push)
    assert fast._push_rotation is not None
    general._push_rotation = None  # force the forward-kinematics path
    for _ in range(200):
        fast.step(np.array([1.0, 2.0]), 1e-3)
        general.step(np.array([1.0, 2.0]), 1e-3)
    np.testing.assert_array_equal(fast.state.q, general.state.q)
    np.testing.assert_array_equal(fast.state.v, general.state.v)


@pytest.mark.parametrize("controller", ["pd", "l1pd"])
def test_the_benchmark_floor_computes_the_library_trajectory(controller: str) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    try:
        from floor import check_against
    finally:
        sys.path.pop(0)
    s = load_scenario("paper-fig4")
    assert check_against(s, controller, simulate(s, controller)) <= 1e-12

"""qp_dynamics: the dynamics hold, and with no bound active it is the paper's J^T F."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robots.planar_arm import PlanarArmParams, build_planar_arm_model, planar_arm
from robots.plant import Plant
from robots.robot import Robot
from tests.qp_helpers import random_states, state
from wbc.qp import ProxsuiteSolver, QPDynamicsAllocator

PLANT = planar_arm()       # the plant's model: same parameters as the controller's
CONTROLLER = planar_arm()  # a separate instance (own pin.Data), as in a run
LIMIT = np.array([40.0, 8.0])


def make(robot: Robot = CONTROLLER, limit=None, **options) -> QPDynamicsAllocator:
    allocator = QPDynamicsAllocator(effort_limit=limit, **options)
    allocator.reset(robot)
    return allocator


ALLOCATOR = make()  # default solver settings (eps_abs = 1e-6)
TIGHT = make()
TIGHT.solver = ProxsuiteSolver(eps_abs=1e-10)  # isolates the identity from solver tolerance


@settings(max_examples=100, deadline=None)
@given(theta=st.floats(-80.0, 80.0), vx=st.floats(-1.0, 1.0), vth=st.floats(-2.0, 2.0),
       fx=st.floats(-300.0, 300.0), fz=st.floats(-300.0, 300.0))
def test_identity_with_the_plants_model(theta, vx, vth, fx, fz) -> None:
    """No bound active: tau = J^T F, and the plant's EE acceleration under it is a_des.

    With eps_abs = 1e-6 the efforts are within ~3e-5 relative (the EE-acceleration metric
    J^T J has eigenvalues down to l^2 cos^2 = 0.09 m^2 at theta = 0); with a tight
    tolerance the identity holds to 1e-7.
    """
    q, v, kin = state(CONTROLLER, theta, 0.1, (vx, vth))
    force = np.array([fx, fz])
    jt = kin.task.jacobian.T @ force
    scale = 1.0 + np.abs(jt).max()
    default = ALLOCATOR.allocate(force, kin)
    assert not default.info["fallback"] and not default.saturated
    np.testing.assert_allclose(default.tau, jt, atol=1e-4 * scale)
    result = TIGHT.allocate(force, kin)
    assert not result.info["fallback"]
    np.testing.assert_allclose(result.tau, jt, atol=1e-7 * scale)
    a_plant = Plant(PLANT, q, v).acceleration(q, v, result.tau, 0.0)
    a_qp = TIGHT.blocks(TIGHT.last_solution.x)["a"]
    np.testing.assert_allclose(a_qp, a_plant, atol=1e-7 * (1.0 + np.abs(a_plant).max()))
    a_des = TIGHT.context.extras["ee_acceleration_target"]
    ee_acc = kin.task.jacobian @ a_plant + kin.task.bias_acceleration
    np.testing.assert_allclose(ee_acc, a_des, atol=1e-7 * (1.0 + np.abs(a_des).max()))


def test_nominal_model_cancels_without_active_bounds() -> None:
    """Controller expects 5 kg, plant carries 10 kg: qp_dynamics still returns J^T F."""
    wrong = planar_arm(PlanarArmParams(object_mass=10.0))
    allocator = make(wrong)
    for _q, _v, kin, force in random_states(CONTROLLER, 30, seed=5):
        result = allocator.allocate(force, kin)
        np.testing.assert_allclose(result.tau, kin.task.jacobian.T @ force, atol=1e-4)


def test_equality_residual_with_active_bounds() -> None:
    allocator = make(limit=LIMIT)
    saturated = 0
    for q, v, kin, force in random_states(CONTROLLER, 100, seed=7):
        result = allocator.allocate(force, kin)
        assert not result.info["fallback"]
        x = allocator.blocks(allocator.last_solution.x)
        residual = (CONTROLLER.mass_matrix(q) @ x["a"] + CONTROLLER.nonlinear_effects(q, v)
                    - x["tau"])
        assert np.abs(residual).max() < 1e-5
        assert (np.abs(result.tau) <= LIMIT).all()
        saturated += result.saturated
    assert saturated > 20


def test_joint_position_limits_become_acceleration_bounds() -> None:
    model = build_planar_arm_model(PlanarArmParams())
    model.lowerPositionLimit = np.array([-1.0, np.deg2rad(-60.0)])
    model.upperPositionLimit = np.array([1.0, np.deg2rad(35.0)])
    limited = Robot(model=model, ee_frame="ee", task_axes=(0, 2), base_joint="base_x")
    q, v, kin = state(limited, 33.0, 0.0, (0.0, 1.0))  # arm rising towards its 35 deg stop
    force = np.array([0.0, 150.0])
    result = make(limited, joint_limit_horizon=0.05).allocate(force, kin)
    horizon = 0.05
    a_max = 2.0 * (model.upperPositionLimit[1] - q[1] - v[1] * horizon) / horizon**2
    assert not result.info["fallback"]
    a = Plant(limited, q, v).acceleration(q, v, result.tau, 0.0)
    assert a[1] <= a_max + 1e-4
    # without the limits the same command would accelerate through the stop
    tau_free = make(CONTROLLER).allocate(force, kin).tau
    a_free = Plant(CONTROLLER, q, v).acceleration(q, v, tau_free, 0.0)
    assert a_free[1] > a_max + 1.0


@pytest.mark.parametrize("solver", ["qpsolvers:daqp", "qpsolvers:quadprog"])
def test_dynamics_backends_agree_with_proxsuite(solver) -> None:
    reference, other = make(limit=LIMIT), make(limit=LIMIT, solver=solver)
    for _q, _v, kin, force in random_states(CONTROLLER, 40, seed=11):
        a = reference.allocate(force, kin)
        b = other.allocate(force, kin)
        np.testing.assert_allclose(a.tau, b.tau, atol=1e-4)

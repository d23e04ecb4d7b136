"""Pinocchio's model of the paper's robot against the closed-form dynamics."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robots.planar_arm import (
    PlanarArmParams,
    analytic_gravity,
    analytic_mass_matrix,
    inverse_kinematics,
    planar_arm,
)
from robots.plant import Plant


@pytest.mark.parametrize("object_mass", [5.0, 10.0, 0.5])
@pytest.mark.parametrize("theta", [-1.2, 0.0, np.pi / 6, 1.0])
def test_mass_matrix_and_gravity_match_closed_form(object_mass, theta):
    p = PlanarArmParams(object_mass=object_mass)
    robot = planar_arm(p)
    q = np.array([0.3, theta])
    np.testing.assert_allclose(robot.mass_matrix(q), analytic_mass_matrix(p, theta), atol=1e-12)
    np.testing.assert_allclose(robot.gravity(q), analytic_gravity(p, theta), atol=1e-12)


def test_coupling_term_is_the_corrected_one(params):
    # Paper eq. (1) prints (m_a / l_a + m_o) l sin(theta); the physics is (m_a l_a + m_o).
    robot = planar_arm(params)
    m = robot.mass_matrix(np.array([0.0, np.pi / 2]))
    assert m[0, 1] == pytest.approx(-(0.4 * 0.5 + 5.0) * 0.3, abs=1e-12)
    assert m[0, 1] != pytest.approx(-(0.4 / 0.5 + 5.0) * 0.3, abs=1e-3)


def test_kinematics_and_jacobian_against_finite_differences(params):
    robot = planar_arm(params)
    q, v = np.array([0.1, 0.4]), np.array([0.3, -0.7])
    kin = robot.kinematics(q, v)
    length, th = params.arm_length, q[1]
    np.testing.assert_allclose(kin.task.position, [q[0] + length * np.cos(th), length * np.sin(th)],
                               atol=1e-14)
    eps = 1e-7
    jac_fd = np.column_stack([
        (robot.task_kinematics(q + eps * e, v).position
         - robot.task_kinematics(q - eps * e, v).position)
        / (2 * eps) for e in np.eye(2)])
    np.testing.assert_allclose(kin.task.jacobian, jac_fd, atol=1e-8)
    np.testing.assert_allclose(kin.task.velocity, kin.task.jacobian @ v, atol=1e-14)
    # Jdot v for x_e = x_b + l cos(theta), z_e = l sin(theta).
    np.testing.assert_allclose(kin.task.bias_acceleration,
                               [-length * np.cos(th) * v[1] ** 2, -length * np.sin(th) * v[1] ** 2],
                               atol=1e-12)


def test_push_on_base_equals_generalized_base_force(params):
    robot = planar_arm(params)
    q, v, tau = np.array([0.0, 0.3]), np.array([0.2, -0.1]), np.array([1.0, 2.0])
    plant = Plant(robot, q, push=lambda t: np.array([7.0, 0.0, 0.0]))
    a_push = plant.acceleration(q, v, tau, 0.0)
    a_tau = pin.aba(robot.model, robot.data, q, v, tau + np.array([7.0, 0.0]))
    np.testing.assert_allclose(a_push, a_tau, atol=1e-12)


def test_inverse_kinematics_round_trip(params):
    q = inverse_kinematics(params, 0.45, 0.2)
    kin = planar_arm(params).kinematics(q, np.zeros(2))
    np.testing.assert_allclose(kin.task.position, [0.45, 0.2], atol=1e-12)


def test_non_positive_mass_is_rejected():
    with pytest.raises(ValueError, match="object_mass"):
        PlanarArmParams(object_mass=-1.0)


def test_robots_provide_what_a_kinematics_pass_reads() -> None:
    """Kinematics depends on the KinematicModel protocol, not on Robot (no import
    circle); every robot of the library must satisfy it, and a pass must run on one."""
    from robots.kinematics import KinematicModel, Kinematics
    from robots.library import PRESETS
    from robots.planar_arm import planar_arm
    from robots.urdf import build_urdf_robot

    for robot in (planar_arm(), build_urdf_robot(PRESETS["z1-rail"], 1.5)[0]):
        assert isinstance(robot, KinematicModel)
        q = pin.neutral(robot.model)
        task = Kinematics(robot, q, np.zeros(robot.model.nv)).task
        assert task.jacobian.shape == (robot.task_dim, robot.model.nv)



def test_mass_matrix_is_exactly_symmetric_on_a_floating_base_robot():
    # Robot.mass_matrix relies on Pinocchio's binding copying CRBA's upper half into the
    # lower half: M == M^T bit for bit, also when its data held another state's M before
    from robots.library import PRESETS
    from robots.urdf import build_urdf_robot

    robot, _ = build_urdf_robot(PRESETS["b1z1"], 1.5)
    lower, upper = -np.ones(robot.model.nq), np.ones(robot.model.nq)
    previous = None
    for _ in range(5):
        q = pin.randomConfiguration(robot.model, lower, upper)
        m = robot.mass_matrix(q)
        assert np.array_equal(m, m.T)
        assert np.array_equal(m, pin.crba(robot.model, robot.model.createData(), q))
        assert previous is None or not np.array_equal(m, previous)
        previous = m

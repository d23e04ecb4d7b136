"""The Pinocchio 4.1 contact plant: standing, friction, lift-off, effort clipping."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robots.contact_plant import (
    ContactPlant,
    ContactPlantProtocol,
    LeggedRobot,
    contact_points,
    load_b1z1,
)

G = 9.81
DT = 1e-3


@pytest.fixture(scope="module")
def robot() -> LeggedRobot:
    return load_b1z1("standing_with_arm_up")


class Hold:
    """Joint-space PD about q0 plus the static efforts of an inverse-dynamics solve.

    The static efforts solve g(q0) = S^T tau + Jc^T f with the weight shared by the four
    contact points (minimum-norm f from the six free-flyer rows, then tau from the rest).
    Gains per joint: Kp = M_jj w^2, Kd = 2 M_jj w (critically damped joint by joint).
    """

    def __init__(self, robot: LeggedRobot, radius: float, omega: float = 80.0) -> None:
        model, q0 = robot.model, robot.q0
        data = model.createData()
        self.q0 = q0
        jc = contact_jacobian(model, data, q0, robot.contact_frames, radius)
        grav = pin.computeGeneralizedGravity(model, data, q0).copy()
        self.forces = np.linalg.lstsq(jc[:, :6].T, grav[:6], rcond=None)[0].reshape(-1, 3)
        self.tau_ff = (grav - jc.T @ self.forces.ravel())[robot.actuated]
        m_diag = np.diag(pin.crba(model, data, q0))[robot.actuated]
        self.kp, self.kd = m_diag * omega**2, 2.0 * m_diag * omega

    def __call__(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.tau_ff + self.kp * (self.q0[7:] - q[7:]) - self.kd * v[6:]


def contact_jacobian(model: pin.Model, data: pin.Data, q: np.ndarray, frames, radius: float
                     ) -> np.ndarray:
    """World-frame velocity Jacobian (3n, nv) of the lowest sphere points."""
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    rows = []
    for f in frames:
        jac = pin.getFrameJacobian(model, data, model.getFrameId(f), pin.LOCAL_WORLD_ALIGNED)
        arm = np.array([0.0, 0.0, -radius])
        rows.append(jac[:3] - pin.skew(arm) @ jac[3:])
    return np.vstack(rows)


def run(plant: ContactPlantProtocol, ctrl, seconds: float):
    """Closed loop at 1 kHz; returns per-step trunk height and contact reports."""
    heights, reports = [], []
    for _ in range(int(round(seconds / DT))):
        plant.step(ctrl(plant.state.q, plant.state.v), DT)
        heights.append(plant.state.q[2])
        reports.append(plant.contact_report())
    return np.array(heights), reports


def ramp_push(force: np.ndarray, start: float = 0.05, rise: float = 0.1):
    return lambda t: force * float(np.clip((t - start) / rise, 0.0, 1.0))


def test_settled_pose_touches_ground(robot):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q0)
    ids = [robot.model.getFrameId(f) for f in robot.contact_frames]
    z = contact_points(robot.model, data, ids, robot.foot_radius)[:, 2]
    assert np.allclose(z, 0.0, atol=1e-12)
    assert robot.model.nv == 24 and robot.actuated.size == 18


def test_stands_for_one_second(robot):
    hold = Hold(robot, robot.foot_radius)
    plant = ContactPlant(robot.model, robot.contact_frames, robot.q0, mu=0.7)
    weight = plant.mass * G
    assert plant.mass == pytest.approx(60.91, abs=0.01)
    heights, reports = run(plant, hold, 1.0)
    last = reports[-1]
    assert np.abs(heights - robot.q0[2]).max() < 0.01
    assert last.normal_force.sum() == pytest.approx(weight, rel=0.02)
    # the weight shares the way the inverse-dynamics solve says it does
    np.testing.assert_allclose(last.normal_force, hold.forces[:, 2], rtol=0.05)
    assert last.slip.max() < 1e-3
    assert last.in_contact.all() and not last.lift_off.any()
    assert (last.lift_off_count == 0).all()
    assert plant.solver_failures == 0


@pytest.mark.parametrize("solver", ["admm", "pgs"])
def test_small_push_holds_large_push_slips(robot, solver):
    # mu = 0.3: with mu = 0.7 a push above mu m g at the trunk (0.53 m up, feet 0.35 m
    # ahead of it) tips the robot over its front feet before the feet slide.
    mu = 0.3
    hold = Hold(robot, robot.foot_radius)
    weight = 60.91 * G
    small = ContactPlant(robot.model, robot.contact_frames, robot.q0, mu=mu, solver=solver,
                         push=ramp_push(np.array([0.3 * mu * weight, 0.0, 0.0])))
    _, rep_small = run(small, hold, 0.6)
    assert rep_small[-1].slip.max() < 1e-3
    assert rep_small[-1].in_contact.all()
    big = ContactPlant(robot.model, robot.contact_frames, robot.q0, mu=mu, solver=solver,
                       push=ramp_push(np.array([1.3 * mu * weight, 0.0, 0.0])))
    _, rep_big = run(big, hold, 0.5)  # the legs yield first: sliding starts near 0.22 s
    slip = np.array([r.slip for r in rep_big]).min(axis=1)  # every foot slips
    assert slip[-1] > 0.05  # the robot is dragged over the ground
    assert slip[-1] > slip[400] + 0.01 > slip[300] + 0.02 > 0.02  # and keeps slipping
    # sliding feet sit on the Coulomb cone: |f_t| = mu f_n
    r = rep_big[-1]
    assert r.in_contact.all()
    ratio = np.linalg.norm(r.tangential_force, axis=1) / r.normal_force
    np.testing.assert_allclose(ratio, mu, rtol=1e-3)


def test_large_push_tips_the_robot_at_mu_07(robot):
    hold = Hold(robot, robot.foot_radius)
    plant = ContactPlant(robot.model, robot.contact_frames, robot.q0, mu=0.7,
                         push=ramp_push(np.array([1.3 * 0.7 * 60.91 * G, 0.0, 0.0])))
    _, reports = run(plant, hold, 0.3)
    last = reports[-1]
    assert list(last.lift_off) == [False, False, True, True]  # rear feet lift
    assert last.slip[:2].max() < 1e-3  # front feet hold
    assert np.all(last.normal_force[2:] == 0.0)


def test_pull_up_lifts_all_feet(robot):
    hold = Hold(robot, robot.foot_radius)
    plant = ContactPlant(robot.model, robot.contact_frames, robot.q0,
                         push=lambda t: np.array([0.0, 0.0, 1.5 * 60.91 * G * (t > 0.1)]))
    heights, reports = run(plant, hold, 0.3)
    normal = np.array([r.normal_force for r in reports])
    assert normal.min() >= 0.0
    assert normal[:100].sum(axis=1).min() > 0.95 * 60.91 * G  # standing before the pull
    last = reports[-1]
    assert np.all(last.normal_force == 0.0)
    assert last.lift_off.all() and (last.lift_off_count >= 1).all()
    assert not last.in_contact.any()
    assert heights[-1] > robot.q0[2] + 0.05


def test_zero_effort_unloads_the_feet(robot):
    plant = ContactPlant(robot.model, robot.contact_frames, robot.q0)
    zero = np.zeros(robot.actuated.size)
    _, reports = run(plant, lambda q, v: zero, 0.15)
    normal = np.array([r.normal_force for r in reports])
    assert normal.min() >= 0.0
    # the legs fold: the feet no longer carry the weight
    assert normal[-20:].sum(axis=1).max() < 0.15 * 60.91 * G
    assert plant.state.q[2] < robot.q0[2] - 0.02


def test_effort_clipping(robot):
    plant = ContactPlant(robot.model, robot.contact_frames, robot.q0)
    ask = np.full(robot.actuated.size, 1e4)
    ask[::2] *= -1.0
    plant.step(ask, DT)
    np.testing.assert_array_equal(np.abs(plant.last_applied_effort), robot.effort_limit)
    np.testing.assert_array_equal(np.sign(plant.last_applied_effort), np.sign(ask))
    assert robot.effort_limit[:3] == pytest.approx([91.0035, 93.33, 140.0])


def test_bad_arguments(robot):
    plant = ContactPlant(robot.model, robot.contact_frames, robot.q0)
    with pytest.raises(ValueError, match="multiple of timestep"):
        plant.step(np.zeros(18), 7e-4)
    with pytest.raises(ValueError, match="tau has shape"):
        plant.step(np.zeros(3), DT)
    with pytest.raises(ValueError, match="not in the model"):
        ContactPlant(robot.model, ["nope"], robot.q0)

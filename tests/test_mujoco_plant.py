"""The MuJoCo check plant: state conversion, same model, same contact behaviour."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robots.contact_plant import ContactPlant, LeggedRobot, load_b1z1
from robots.mujoco_plant import MujocoContactPlant
from tests.test_contact_plant import DT, G, Hold, ramp_push, run


@pytest.fixture(scope="module")
def robot() -> LeggedRobot:
    return load_b1z1("standing_with_arm_up")


def mujoco_plant(robot: LeggedRobot, **kw) -> MujocoContactPlant:
    return MujocoContactPlant(robot.model, robot.contact_frames, robot.q0, urdf=robot.urdf,
                              locked_joints=robot.locked_joints, **kw)


def random_state(robot: LeggedRobot, rng: np.random.Generator):
    model = robot.model
    q = robot.q0.copy()
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.standard_normal(4)
    q[3:7] = quat / np.linalg.norm(quat)
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    q[7:] = rng.uniform(lo, hi)
    return q, rng.standard_normal(model.nv)


def test_state_round_trip_and_kinematics(robot):
    plant = mujoco_plant(robot)
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(7)
    for _ in range(5):
        q, v = random_state(robot, rng)
        plant.to_mujoco(q, v)
        q_back, v_back = plant.from_mujoco()
        np.testing.assert_allclose(q_back, q, atol=1e-14)
        np.testing.assert_allclose(v_back, v, atol=1e-14)
        # foot positions from both libraries
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        ids = [model.getFrameId(f) for f in robot.contact_frames]
        pin_feet = np.array([data.oMf[i].translation for i in ids])
        np.testing.assert_allclose(plant.foot_positions(), pin_feet, atol=1e-9)
        # foot velocities: checks qvel = [world linear, body angular] against v (local)
        for i, body in zip(ids, plant._feet, strict=True):
            vel = np.zeros(6)  # [angular, linear], world orientation, at the body origin
            mujoco.mj_objectVelocity(plant.mj_model, plant.mj_data, mujoco.mjtObj.mjOBJ_BODY,
                                     body, vel, 0)
            twist = pin.getFrameVelocity(model, data, i, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(vel[3:], twist.linear, atol=1e-9)
            np.testing.assert_allclose(vel[:3], twist.angular, atol=1e-9)
        # same inertia: equal kinetic energy, and the same motion after a small step
        m_mj = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(plant.mj_model, plant.mj_data, m_mj)  # MuJoCo 4 signature
        qvel = plant.mj_data.qvel.copy()
        energy_pin = 0.5 * v @ pin.crba(model, data, q) @ v
        # rel 1e-7: MuJoCo zeroed the dummy base link's 1e-6 kg m^2 products of inertia
        assert 0.5 * qvel @ m_mj @ qvel == pytest.approx(energy_pin, rel=1e-7)
        # MuJoCo integrates on R3 x SO(3): p += h p_dot (world), R <- R exp(h omega_body)
        qpos = plant.mj_data.qpos.copy()
        mujoco.mj_integratePos(plant.mj_model, qpos, qvel, 1e-3)
        plant.mj_data.qpos[:] = qpos
        mujoco.mj_forward(plant.mj_model, plant.mj_data)
        rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        expected = pin.integrate(model, q, 1e-3 * v)
        expected[:3] = q[:3] + 1e-3 * rot @ v[:3]
        np.testing.assert_allclose(plant.from_mujoco()[0], expected, atol=1e-12)


def test_same_model(robot):
    plant = mujoco_plant(robot)
    assert plant.mj_model.body_subtreemass[0] == pytest.approx(plant.mass, rel=1e-12)
    assert plant.mj_model.nv == robot.model.nv == 24
    np.testing.assert_allclose(plant.mj_model.opt.gravity, [0.0, 0.0, -G])


def test_standing_agrees_with_pinocchio(robot):
    hold = Hold(robot, robot.foot_radius)
    mj = mujoco_plant(robot)
    pn = ContactPlant(robot.model, robot.contact_frames, robot.q0)
    h_mj, rep_mj = run(mj, hold, 0.5)
    h_pn, rep_pn = run(pn, hold, 0.5)
    weight = mj.mass * G
    assert rep_mj[-1].normal_force.sum() == pytest.approx(weight, rel=0.02)
    assert rep_mj[-1].normal_force.sum() == pytest.approx(rep_pn[-1].normal_force.sum(),
                                                          rel=0.02)
    np.testing.assert_allclose(rep_mj[-1].normal_force, rep_pn[-1].normal_force, rtol=0.05)
    assert abs(h_mj[-1] - h_pn[-1]) < 5e-3
    assert np.abs(h_mj - robot.q0[2]).max() < 0.01
    assert rep_mj[-1].slip.max() < 1e-3 and rep_mj[-1].in_contact.all()
    assert not rep_mj[-1].lift_off.any()


def test_friction_agrees(robot):
    mu, weight = 0.3, 60.91 * G
    hold = Hold(robot, robot.foot_radius)
    small = mujoco_plant(robot, mu=mu, push=ramp_push(np.array([0.3 * mu * weight, 0, 0])))
    assert run(small, hold, 0.5)[1][-1].slip.max() < 1e-3
    push = ramp_push(np.array([1.3 * mu * weight, 0.0, 0.0]))
    plants = [mujoco_plant(robot, mu=mu, push=push),
              ContactPlant(robot.model, robot.contact_frames, robot.q0, mu=mu, push=push)]
    x, front_slip = [], []
    for plant in plants:
        _, reports = run(plant, hold, 0.5)
        x.append(plant.state.q[0])
        front_slip.append(reports[-1].slip[:2])
        # sliding: total friction = mu * total normal force (last 0.1 s, averaged)
        tangential = sum(np.linalg.norm(r.tangential_force, axis=1).sum() for r in reports[-100:])
        normal = sum(r.normal_force.sum() for r in reports[-100:])
        assert tangential / normal == pytest.approx(mu, rel=0.03)
    assert x[0] > 0.1 and abs(x[0] - x[1]) < 5e-3
    np.testing.assert_allclose(front_slip[0], front_slip[1], rtol=0.15)


def test_pull_up_lifts_and_clipping(robot):
    hold = Hold(robot, robot.foot_radius)
    plant = mujoco_plant(robot, push=lambda t: np.array([0.0, 0.0, 1.5 * 60.91 * G]))
    _, reports = run(plant, hold, 0.15)
    normal = np.array([r.normal_force for r in reports])
    assert normal.min() >= 0.0
    assert np.all(reports[-1].normal_force == 0.0) and reports[-1].lift_off.all()
    ask = np.full(robot.actuated.size, -1e4)
    plant.step(ask, DT)
    np.testing.assert_array_equal(plant.last_applied_effort, -robot.effort_limit)
    np.testing.assert_array_equal(plant.mj_data.qfrc_applied[plant._mj_tau_idx],
                                  -robot.effort_limit)

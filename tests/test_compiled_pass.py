"""The compiled Pinocchio pass (``_l1wbc_tick.DynamicsPass``) gives Pinocchio's Python
numbers: M, h, and each frame's position, velocity, linear Jacobian and Jdot v, on the
library's robots (free flyer, revolute, prismatic joints) and on random chains of every
joint kind it rebuilds (unaligned axes included); a joint it cannot rebuild is refused by
name; a Kinematics object answers every lookup as Pinocchio's Python pass does."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from robots.compiled_pass import CompiledPass, unsupported_joints
from robots.extension import has_dynamics_pass
from robots.library import PRESETS
from robots.planar_arm import PlanarArmParams, planar_arm
from robots.urdf import build_urdf_robot

pytestmark = pytest.mark.skipif(not has_dynamics_pass(),
                                reason="the compiled Pinocchio pass is not built")


def _python_pass(model: pin.Model, frames: list[int], q: np.ndarray, v: np.ndarray):
    """What robots.kinematics.Kinematics and robots.robot.Robot compute, call by call."""
    data, dynamics = model.createData(), model.createData()
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, data)
    lwa = pin.LOCAL_WORLD_ALIGNED
    positions, velocities, jacobians, biases = [], [], [], []
    for f in frames:
        positions.append(pin.updateFramePlacement(model, data, f).translation.copy())
        velocities.append(pin.getFrameVelocity(model, data, f, lwa).linear.copy())
        jacobians.append(pin.getFrameJacobian(model, data, f, lwa)[:3])
        biases.append(pin.getFrameClassicalAcceleration(model, data, f, lwa).linear.copy())
    return (pin.crba(model, dynamics, q).copy(), pin.nonLinearEffects(model, dynamics, q, v),
            np.array(positions), np.array(velocities), np.vstack(jacobians),
            np.concatenate(biases))


def _compare(model: pin.Model, frames: list[int], states: int = 6, seed: int = 0) -> float:
    """The largest difference between the two passes over random states, relative to
    each quantity's size."""
    rng = np.random.default_rng(seed)
    compiled = CompiledPass(model, frames)
    lower = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -1.0)
    upper = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, 1.0)
    worst = 0.0
    for _ in range(states):
        q = pin.randomConfiguration(model, np.maximum(lower, -3.0), np.minimum(upper, 3.0))
        v = rng.standard_normal(model.nv)
        out = compiled.kinematics(q, v)
        m, h = compiled.dynamics(q, v)
        ref = _python_pass(model, frames, q, v)
        got = (m, h, out.positions, out.velocities, out.jacobians, out.biases)
        for name, a, b in zip(("M", "h", "positions", "velocities", "jacobians", "biases"),
                              got, ref, strict=True):
            assert a.shape == b.shape, name
            scale = max(1.0, float(np.abs(b).max()))
            worst = max(worst, float(np.abs(a - b).max()) / scale)
        assert np.array_equal(m, m.T)
    return worst


@pytest.mark.parametrize("name", list(PRESETS))
def test_the_compiled_pass_equals_pinocchios_python_calls_on_the_library_robots(name):
    robot, _ = build_urdf_robot(PRESETS[name], 1.5)
    frames = [robot.frame_id(f) for f in (robot.ee_frame, *robot.contact_frames)]
    assert _compare(robot.model, frames) < 1e-13


def test_the_compiled_pass_on_the_papers_robot_and_unaligned_joints():
    robot = planar_arm(PlanarArmParams())
    assert _compare(robot.model, [robot.ee_frame_id]) < 1e-13
    # a chain of every rebuilt joint kind with random axes, placements and inertias
    rng = np.random.default_rng(4)
    model = pin.Model()
    kinds = [pin.JointModelFreeFlyer(), pin.JointModelRX(), pin.JointModelPY(),
             pin.JointModelRUBZ(), pin.JointModelSpherical(), pin.JointModelTranslation(),
             pin.JointModelPlanar()]
    for axis_kind in (pin.JointModelRevoluteUnaligned, pin.JointModelPrismaticUnaligned):
        axis = rng.standard_normal(3)
        kinds.append(axis_kind(*(axis / np.linalg.norm(axis))))
    parent = 0
    for i, joint in enumerate(kinds):
        placement = pin.SE3(pin.exp3(rng.standard_normal(3)), rng.standard_normal(3))
        parent = model.addJoint(parent if i % 3 else max(parent - 1, 0), joint, placement,
                                f"j{i}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
        model.addFrame(pin.Frame(f"f{i}", parent, pin.SE3.Random(), pin.FrameType.OP_FRAME))
    model.armature = rng.uniform(0.0, 0.1, model.nv)
    frames = [model.getFrameId(f"f{i}") for i in range(len(kinds))]
    assert not unsupported_joints(model)
    assert _compare(model, frames, states=10) < 1e-12


def test_a_joint_the_pass_cannot_rebuild_is_named():
    model = pin.Model()
    model.addJoint(0, pin.JointModelHZ(0.1), pin.SE3.Identity(), "screw")
    assert unsupported_joints(model) == ["screw (JointModelHZ)"]
    with pytest.raises(ValueError, match="screw"):
        CompiledPass(model, [])


@pytest.mark.parametrize("name", ["b1z1", "anymal-kinova"])
def test_kinematics_on_the_compiled_pass_answers_as_pinocchios_python_pass(name):
    robot, q0 = build_urdf_robot(PRESETS[name], 1.5)
    reference, _ = build_urdf_robot(PRESETS[name], 1.5)
    reference.compiled_kinematics = False
    assert robot.compiled_pass() is not None and reference.compiled_pass() is None
    rng = np.random.default_rng(2)
    q = pin.integrate(robot.model, q0, 0.1 * rng.standard_normal(robot.model.nv))
    v = rng.standard_normal(robot.model.nv)
    fast, slow = robot.kinematics(q, v), reference.kinematics(q, v)
    for frame in ("tool", *robot.contact_frames, robot.base_joint):  # (the base: Python)
        if not robot.model.existFrame(frame):
            continue
        for lookup in ("position", "velocity", "jacobian", "bias_acceleration", "rotation",
                       "spatial_jacobian", "angular_velocity"):
            np.testing.assert_array_equal(getattr(fast, lookup)(frame),
                                          getattr(slow, lookup)(frame), err_msg=lookup)
    for part in ("position", "velocity", "jacobian", "bias_acceleration", "state"):
        np.testing.assert_array_equal(getattr(fast.task, part), getattr(slow.task, part))
    np.testing.assert_array_equal(fast.mass_matrix(), slow.mass_matrix())
    np.testing.assert_array_equal(fast.nonlinear_effects(), slow.nonlinear_effects())
    jacobians, biases = fast.stacked(robot.contact_frame_ids)
    np.testing.assert_array_equal(jacobians, np.vstack([slow.jacobian(f)
                                                        for f in robot.contact_frames]))
    np.testing.assert_array_equal(biases, np.concatenate(
        [slow.bias_acceleration(f) for f in robot.contact_frames]))
    robot.kinematics(q, v)
    with pytest.raises(RuntimeError, match="stale"):
        fast.position("tool")  # an older pass refuses lookups, compiled or not


def test_l1wbc_tick_python_turns_the_compiled_pass_off(tmp_path):
    code = ("from robots.library import PRESETS; from robots.urdf import build_urdf_robot; "
            "r, q = build_urdf_robot(PRESETS['z1-rail'], 1.5); "
            "print(r.compiled_pass() is None, r.kinematics(q, 0 * q)._compiled is None)")
    for value, expected in (("python", "True True"), ("compiled", "False False")):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             cwd=tmp_path, env={**os.environ, "L1WBC_TICK": value},
                             check=True, timeout=120)
        assert out.stdout.strip() == expected, (value, out.stdout, out.stderr)


def test_a_robot_pickles_and_copies_without_its_compiled_pass_and_rebuilds_it():
    import copy
    import pickle

    robot, q0 = build_urdf_robot(PRESETS["z1-rail"], 1.5)
    v = np.linspace(-0.3, 0.3, robot.model.nv)
    before = robot.kinematics(q0, v).mass_matrix().copy()
    assert robot.compiled_pass() is not None
    for twin in (pickle.loads(pickle.dumps(robot)), copy.deepcopy(robot)):
        assert "_compiled_pass" not in twin.__dict__
        np.testing.assert_array_equal(twin.kinematics(q0, v).mass_matrix(), before)
        rebuilt = twin.compiled_pass()
        assert rebuilt is not None and rebuilt is not robot.compiled_pass()


def test_a_changed_model_is_seen_after_forget_compiled_pass():
    robot, q0 = build_urdf_robot(PRESETS["z1-rail"], 1.5)
    v = np.zeros(robot.model.nv)
    m0 = robot.kinematics(q0, v).mass_matrix().copy()
    inertia = robot.model.inertias[2]
    robot.model.inertias[2] = pin.Inertia(2.0 * inertia.mass, inertia.lever, inertia.inertia)
    robot.forget_compiled_pass()
    m1 = robot.kinematics(q0, v).mass_matrix()
    assert not np.array_equal(m0, m1)
    np.testing.assert_array_equal(m1, pin.crba(robot.model, robot.model.createData(), q0))


def test_the_feet_read_at_once_are_the_lookups_on_either_pass() -> None:
    """``Kinematics.points`` (what the gait's stepper reads every tick): read-only views of
    the compiled pass, the same numbers as the one-frame lookups and as Pinocchio's Python
    pass; a frame order that is not the pass's is stacked from the lookups."""
    robot, q0 = build_urdf_robot(PRESETS["b1z1"], 1.5)
    v = np.random.default_rng(3).standard_normal(robot.model.nv)
    feet = tuple(robot.contact_frame_ids)
    answers = {}
    for compiled in (True, False):
        robot.compiled_kinematics = compiled
        kin = robot.kinematics(q0, v)
        positions, velocities = kin.points(feet)
        assert positions.shape == velocities.shape == (4, 3)
        np.testing.assert_array_equal(positions, [kin.position(f) for f in feet])
        np.testing.assert_array_equal(velocities, [kin.velocity(f) for f in feet])
        backwards = kin.points(feet[::-1])[0]
        np.testing.assert_array_equal(backwards, positions[::-1])
        if compiled:
            assert not positions.flags.writeable and not velocities.flags.writeable
        answers[compiled] = positions, velocities
    for a, b in zip(answers[True], answers[False], strict=True):
        np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-12)

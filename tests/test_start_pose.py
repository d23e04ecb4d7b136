"""Start poses in the scenario file: joint positions by name (``robot.start_joints``) and,
for a floating base, the trunk's pose (``robot.start_trunk``), on top of the SRDF keyframe
or the neutral configuration; legged robots are settled onto the ground from it. Bad
values are refused naming the key, and a file with them runs and reruns through the
installed ``l1wbc`` from another directory."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from robots.errors import ConfigError
from scenarios import models
from scenarios.build import load_scenario
from tests.cli_helpers import installed

PANDA_DEFAULT = {"panda_joint1": 0.0, "panda_joint2": -0.785398163397, "panda_joint3": 0.0,
                 "panda_joint4": -2.35619449019, "panda_joint5": 0.0,
                 "panda_joint6": 1.57079632679, "panda_joint7": 0.785398163397}
"""The Panda's SRDF ``default`` pose [rad], given here instead of the SRDF."""


def _start(name: str, *overrides: str) -> tuple[pin.Model, np.ndarray]:
    s = load_scenario(name, list(overrides))
    return models.plant_robot(s).model, models.initial_configuration(s)


def _joint(model: pin.Model, q: np.ndarray, name: str) -> float:
    return float(q[model.idx_qs[model.getJointId(name)]])


def test_joint_positions_by_name_replace_the_keyframes() -> None:
    """b1z1: the arm's first joint turned by 0.3 rad, the rest of the keyframe kept, the
    feet on the ground after settling."""
    model, keyframe = _start("b1z1-reach")
    model, q0 = _start("b1z1-reach", "robot.start_joints={joint1 = 0.3}")
    assert _joint(model, q0, "joint1") == 0.3
    others = [n for n in model.names[2:] if n != "joint1"]
    assert all(_joint(model, q0, n) == _joint(model, keyframe, n) for n in others)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    feet = [data.oMf[model.getFrameId(f)].translation[2]
            for f in ("FL_foot", "FR_foot", "RL_foot", "RR_foot")]
    assert min(feet) == pytest.approx(0.0, abs=1e-12)


def test_the_trunk_pose_is_given_and_the_robot_settled() -> None:
    """x, y and yaw as given; z moved so the lowest foot touches the ground."""
    model, q0 = _start("b1z1-reach", "robot.start_trunk=[0.5, -0.2, 0.9, 0.0, 0.0, 0.7]")
    assert q0[:2] == pytest.approx([0.5, -0.2], abs=1e-15)
    rotation = pin.Quaternion(q0[6], *q0[3:6]).toRotationMatrix()
    assert rotation == pytest.approx(pin.rpy.rpyToMatrix(0.0, 0.0, 0.7), abs=1e-12)
    _, standing = _start("b1z1-reach")
    assert q0[2] == pytest.approx(standing[2], abs=1e-9)  # settled: the keyframe's height


@pytest.mark.parametrize(("override", "key", "needle"), [
    ("robot.start_joints={jont1 = 0.3}", "robot.start_joints.jont1",
     "did you mean 'joint1'"),
    ("robot.start_joints={joint1 = 9.0}", "robot.start_joints.joint1", "outside the URDF's"),
    ("robot.start_joints={root_joint = 0.0}", "robot.start_joints.root_joint",
     "robot.start_trunk"),
    ("robot.start_trunk=[0.0, 0.0, 0.5]", "robot.start_trunk", "[x, y, z, roll, pitch, yaw]"),
    ("robot.start_trunk=[0.0, 0.0, 0.5, 0.0, nan, 0.0]", "robot.start_trunk[4]", "finite"),
])
def test_bad_start_poses_are_refused_by_key(override: str, key: str, needle: str) -> None:
    with pytest.raises(ConfigError) as error:
        _start("b1z1-reach", override)
    assert error.value.key == key and needle in str(error.value), str(error.value)


def test_a_trunk_pose_needs_a_floating_base() -> None:
    with pytest.raises(ConfigError) as error:
        _start("z1-rail-reach", "robot.start_trunk=[0, 0, 0, 0, 0, 0]")
    assert error.value.key == "robot.start_trunk" and "free_flyer" in str(error.value)


SCENARIO = """
name = "panda-no-srdf"
controllers = ["pd"]
duration = 0.1

[robot]
kind = "urdf"
urdf = "panda_description/urdf/panda.urdf"
root_joint = "fixed"
tool_frame = "panda_hand_tcp"
locked_joints = ["panda_finger_joint1", "panda_finger_joint2"]
start_joints = {JOINTS}

[command]
delta = [0.05, 0.0, 0.0]

[controller]
allocator = "qp_wbc"
"""


def test_a_robot_without_an_srdf_starts_where_the_file_says(tmp_path: Path) -> None:
    """A Panda with no SRDF: the file's joint angles are the start (the first logged q),
    and the written scenario.toml keeps them and reruns from its own folder."""
    joints = "{ " + ", ".join(f"{k} = {v!r}" for k, v in PANDA_DEFAULT.items()) + " }"
    project, elsewhere = tmp_path / "project", tmp_path / "elsewhere"
    project.mkdir()
    elsewhere.mkdir()
    (project / "panda.toml").write_text(SCENARIO.replace("{JOINTS}", joints))
    first = installed("run", "../project/panda.toml", "--out", "out", cwd=elsewhere)
    assert first.returncode == 0, first.stderr
    q = np.load(next((elsewhere / "out").glob("pd*.npz")))["q"][0]
    assert q[:7] == pytest.approx(list(PANDA_DEFAULT.values()), abs=1e-12)
    written = (elsewhere / "out" / "scenario.toml").read_text()
    assert "start_joints = {" in written and "panda_joint4 = -2.35619449019" in written
    again = installed("run", "scenario.toml", "--out", "again", cwd=elsewhere / "out")
    assert again.returncode == 0, again.stderr
    assert not math.isnan(float(np.load(next((elsewhere / "out" / "again").glob("pd*.npz")))
                                ["q"][-1][0]))


ANYMAL_KINOVA = """
name = "anymal-kinova"
controllers = ["l1pd"]
duration = 0.4

[robot]
kind = "urdf"
urdf = "anymal_b_simple_description/robots/anymal-kinova.urdf"
root_joint = "free_flyer"
tool_frame = "j2s6s200_end_effector"
contact_frames = {FEET}
start_joints = { j2s6s200_joint_2 = 3.4, j2s6s200_joint_3 = 1.3, j2s6s200_joint_4 = -2.07, \
j2s6s200_joint_5 = 1.4 }

[command]
delta = [0.0, 0.0, 0.0]

[controller]
allocator = "qp_wbc"
"""


@pytest.mark.parametrize(("urdf", "trunk_frame", "hips"), [
    ("go2_description/urdf/go2.urdf", "base", "thigh_joint"),
    ("go1_description/urdf/go1.urdf", "trunk", "thigh_joint"),
    ("a1_description/urdf/a1.urdf", "trunk", "thigh_joint"),
    ("b1_description/urdf/b1.urdf", "trunk", "thigh_joint"),
    ("anymal_b_simple_description/robots/anymal.urdf", "base", "HFE"),
    ("hyq_description/robots/hyq_no_sensors.urdf", "trunk", "hfe_joint"),
    ("solo_description/robots/solo12.urdf", "base_link", "HFE")])
def test_a_legged_robot_without_a_pose_stands_its_feet_under_its_hips(
        urdf: str, trunk_frame: str, hips: str) -> None:
    """No keyframe, no joint positions: the legs by IK, every foot on the ground straight
    below the joint its leg swings from (1 mm, in the trunk's frame), inside the limits."""
    from robots.standing import IK_TOLERANCE
    from robots.urdf import UrdfRobotSpec, build_urdf_robot

    spec = UrdfRobotSpec(name="legged", urdf=urdf, root_joint="free_flyer",
                         tool_frame=trunk_frame, contact_frames=("auto",))
    robot, q0 = build_urdf_robot(spec, 0.0)
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, q0)
    trunk = data.oMi[1]
    hip_joints = [n for n in model.names if n.endswith(hips)]
    assert len(hip_joints) == len(robot.contact_frames) == 4
    for foot in robot.contact_frames:
        fid = model.getFrameId(foot)
        chain = [model.names[j] for j in model.supports[model.frames[fid].parentJoint]]
        hip = next(n for n in chain if n in hip_joints)
        offset = trunk.actInv(data.oMf[model.getFrameId(foot)]).translation \
            - trunk.actInv(data.oMi[model.getJointId(hip)]).translation
        assert np.abs(offset[:2]).max() < IK_TOLERANCE, (foot, offset)
        assert data.oMf[model.getFrameId(foot)].translation[2] == pytest.approx(0, abs=5e-3)
    legs = q0[7:]
    assert (legs >= model.lowerPositionLimit[7:] - 1e-12).all()
    assert (legs <= model.upperPositionLimit[7:] + 1e-12).all()


def test_anymal_kinova_without_an_srdf_stands_and_holds(tmp_path: Path) -> None:
    """The legs by IK, the arm from the file's angles: the run holds the tool (the
    installed l1wbc, from another folder)."""
    (tmp_path / "ak.toml").write_text(ANYMAL_KINOVA.replace("{FEET}", '["auto"]'))
    result = installed("run", "ak.toml", "--out", "out", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    metrics = (tmp_path / "out" / "metrics.json").read_text()
    assert '"status": "ok"' in metrics


def test_one_foot_named_twice_is_refused(tmp_path: Path) -> None:
    """``*_FOOT`` also matches ANYmal's ``*_ADAPTER_TO_FOOT`` frames, fixed on the feet:
    refused before the run, naming the two frames, instead of a singular QP every tick."""
    (tmp_path / "ak.toml").write_text(ANYMAL_KINOVA.replace("{FEET}", '["*_FOOT"]'))
    result = installed("check", "ak.toml", cwd=tmp_path)
    assert result.returncode == 2
    assert ("robot.contact_frames" in result.stderr and "name one foot twice: "
            "'LF_ADAPTER_TO_FOOT' and 'LF_FOOT' are the same point" in result.stderr)
    assert "Traceback" not in result.stderr


def test_a_stance_height_raises_the_trunk_over_feet_that_stay_put() -> None:
    """``robot.stance_height``: the trunk at the given height, x, y and orientation kept,
    each foot where it stood (to the IK's 1e-9), the legs within their limits; the plant
    and the controllers start from the same q."""
    model, standing = _start("b1z1-reach")
    s = load_scenario("b1z1-reach", ["robot.stance_height=0.55"])
    q0 = models.initial_configuration(s)
    assert q0[2] == 0.55 and np.array_equal(q0[:2], standing[:2])
    assert np.array_equal(q0[3:7], standing[3:7])
    data, before = model.createData(), model.createData()
    pin.framesForwardKinematics(model, data, q0)
    pin.framesForwardKinematics(model, before, standing)
    for foot in ("FL_foot", "FR_foot", "RL_foot", "RR_foot"):
        fid = model.getFrameId(foot)
        assert np.abs(data.oMf[fid].translation - before.oMf[fid].translation).max() < 1e-8
    assert (q0[7:] >= model.lowerPositionLimit[7:]).all()
    assert (q0[7:] <= model.upperPositionLimit[7:]).all()
    plant = models.plant_robot(s)
    np.testing.assert_array_equal(models.controller_robot(s).model.nq, plant.model.nq)


@pytest.mark.parametrize(("scenario", "override", "needle"), [
    ("b1z1-reach", "robot.stance_height=0.9", "out of the legs' reach"),
    ("b1z1-reach", 'robot.stance_height="tall"', "a height in m or 'strongest'"),
    ("b1z1-reach", "robot.stance_height=0.0", "must lie in (0, 10] m"),
    ("z1-rail-reach", "robot.stance_height=0.5", "free_flyer"),
])
def test_bad_stance_heights_are_refused_by_key(scenario: str, override: str,
                                               needle: str) -> None:
    with pytest.raises(ConfigError) as error:
        _start(scenario, override)
    assert error.value.key == "robot.stance_height" and needle in str(error.value), \
        str(error.value)

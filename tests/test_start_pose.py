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

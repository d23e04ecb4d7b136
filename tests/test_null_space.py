"""A redundant arm's null space is held under every fixed-base allocator: the posture
efforts change no task acceleration (a matrix identity), the force reported to the L1
layer stays the command, and the Panda (7 joints, 3 task axes), which diverged under
``jt``, runs through the installed l1wbc under ``jt``, ``qp_force`` and ``qp_dynamics``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from scenarios import models
from scenarios.build import load_scenario
from tests.cli_helpers import installed
from wbc.allocation import JacobianTranspose
from wbc.null_space import NullSpacePosture, is_redundant, task_force_map

SCENARIO = """
name = "panda-reach"
description = "Franka Panda: 4 kg object, 2 kg expected"
controllers = ["l1pd"]
duration = 4.0

[robot]
kind = "urdf"
urdf = "panda_description/urdf/panda.urdf"
srdf = "panda_description/srdf/panda.srdf"
keyframe = "default"
root_joint = "fixed"
tool_frame = "panda_hand_tcp"
locked_joints = ["panda_finger_joint1", "panda_finger_joint2"]

[plant]
object_mass = 4.0

[command]
delta = [0.1, 0.0, 0.05]
t_start = 1.0
t_end = 2.0

[controller]
expected_mass = 2.0

[controller.l1]
k = 150.0
"""



@pytest.fixture()
def panda_file(tmp_path: Path) -> Path:
    path = tmp_path / "panda-reach.toml"
    path.write_text(SCENARIO)
    return path


def test_the_posture_changes_no_task_acceleration(panda_file: Path) -> None:
    """J M^-1 N^T tau_0 = 0 and the dynamically consistent force of J^T F + tau_null is F,
    at random configurations of the Panda; the paper's robot and legged robots get none."""
    s = load_scenario(str(panda_file))
    robot = models.controller_robot(s)
    assert is_redundant(robot)
    assert not is_redundant(models.controller_robot(load_scenario("paper-fig4")))
    assert not is_redundant(models.controller_robot(load_scenario("b1z1-reach")))
    rng = np.random.default_rng(4)
    q0 = models.initial_configuration(s)
    posture = NullSpacePosture()
    posture.reset(robot)
    for _ in range(5):
        q = q0 + 0.3 * rng.standard_normal(q0.shape)
        v = rng.standard_normal(robot.model.nv)
        kin = robot.kinematics(q, v)
        null = posture.torque(kin)
        assert np.abs(null).max() > 1.0  # a real posture effort (gravity, the PD)
        jac, m = kin.task.jacobian, kin.mass_matrix()
        np.testing.assert_allclose(jac @ np.linalg.solve(m, null), 0.0, atol=1e-10)
        force = rng.standard_normal(robot.task_dim) * 20.0
        np.testing.assert_allclose(task_force_map(kin) @ (force @ jac + null), force,
                                   atol=1e-9)


def test_jt_adds_the_posture_and_reports_the_command(panda_file: Path) -> None:
    s = load_scenario(str(panda_file))
    robot = models.controller_robot(s)
    kin = robot.kinematics(models.initial_configuration(s), np.zeros(robot.model.nv))
    alloc = JacobianTranspose()
    alloc.reset(robot)
    force = np.array([3.0, -5.0, 40.0])
    result = alloc.allocate(force, kin)
    np.testing.assert_allclose(result.applied_force, force)
    m = kin.mass_matrix()
    jac = kin.task.jacobian
    extra = result.tau - force @ jac  # the posture's efforts: no task acceleration
    assert np.abs(extra).max() > 1.0
    np.testing.assert_allclose(jac @ np.linalg.solve(m, extra), 0.0, atol=1e-10)


def test_a_redundant_arm_holds_under_every_allocator(panda_file: Path, tmp_path: Path) -> None:
    """The Panda diverged under l1pd@jt (at 1.6 s) before the posture; now each allocator
    ends the run ok with the tool error qp_wbc gets (1.35 mm steady). One l1wbc run, the
    three allocators as its controllers."""
    allocators = ("jt", "qp_force", "qp_dynamics")
    specs = [arg for a in allocators for arg in ("--controller", f"l1pd@{a}")]
    run = installed("run", str(panda_file), *specs, "--out", "out", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    for allocator in allocators:
        m = metrics[f"l1pd@{allocator}"]
        assert m["status"] == "ok", allocator
        assert m["ss_error_norm_mm"] < 2.0 and m["max_error_mm"] < 10.0, allocator

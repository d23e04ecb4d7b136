"""The ``anymal-kinova`` preset, a second legged manipulator: its feet found by name and
ordered, its SRDF pose standing on the ground, and its built-in scenario holding the tool
with L1 + PD where PD alone sags (the same gains as the B1 + Z1)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from scenarios import models
from scenarios.build import load_scenario
from scenarios.runner import simulate


def test_the_preset_stands_on_its_four_feet_in_order() -> None:
    s = load_scenario("anymal-kinova-reach")
    robot, q0 = models.plant_robot(s), models.initial_configuration(s)
    assert robot.contact_frames == ("LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q0)
    heights = [data.oMf[robot.model.getFrameId(f)].translation[2] for f in robot.contact_frames]
    assert max(heights) == pytest.approx(0.0, abs=5e-3) and min(heights) == pytest.approx(0.0)
    assert robot.model.nv == 24 and robot.task_dim == 3  # 6 + 12 legs + 6 arm joints


def test_l1pd_holds_the_tool_where_pd_sags() -> None:
    """Before the ramp (t in [0.6, 1.0] s, the tool held): PD sags by its steady offset
    (22.9 mm over the full run), L1 + PD stays within 3 mm (1.41 mm steady)."""
    s = load_scenario("anymal-kinova-reach", ["duration=1.0"])
    errors = {}
    for controller in ("pd", "l1pd"):
        log = simulate(s, controller)
        assert log.status == "ok"
        held = log.t >= 0.6
        errors[controller] = float(np.max(np.linalg.norm(
            log.X[held][:, 0::2] - log.r[held], axis=1)))
    assert errors["pd"] > 10e-3 and errors["l1pd"] < 3e-3, errors

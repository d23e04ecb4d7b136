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
    (22.9 mm over the full run), L1 + PD stays within 3 mm (1.41 mm steady), and with the
    scenario's T_s = 2 ms its x error no longer oscillates (at 10 ms: a 7 Hz ripple of
    about 0.4 mm peak to peak in that window, 0.02 mm at 2 ms)."""
    errors, ripple = {}, {}
    for controller, period in (("pd", 0.002), ("l1pd", 0.002), ("l1pd", 0.01)):
        s = load_scenario("anymal-kinova-reach", ["duration=1.0",
                                                  f"controller.l1.adaptation_period={period}"])
        log = simulate(s, controller)
        assert log.status == "ok"
        held = log.t >= 0.6
        error = log.X[held][:, 0::2] - log.r[held]
        errors[controller, period] = float(np.max(np.linalg.norm(error, axis=1)))
        ripple[controller, period] = float(np.ptp(error[:, 0]))
    assert errors["pd", 0.002] > 10e-3 and errors["l1pd", 0.002] < 3e-3, errors
    assert ripple["l1pd", 0.002] < 0.05e-3 < 0.3e-3 < ripple["l1pd", 0.01], ripple

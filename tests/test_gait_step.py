"""The gait's compiled step between events (``_l1wbc_tick.GaitStep``, taken by
:class:`~wbc.legged.stepping.Stepper` on flat ground) gives the Python stepper's numbers bit
for bit: the same stance, swing targets, touchdown times and early landings, tick by tick
over trotting, fast-trotting, crawling and gait-switching runs, and it leaves every tick
with an event (a lift-off, a switch) to the Python code."""

from __future__ import annotations

import math
import os

import numpy as np
import pinocchio as pin
import pytest

from scenarios import models
from scenarios.build import load_scenario
from scenarios.runner import simulate
from wbc.legged.stepping import Stepper
from wbc.legged.trunk import trunk_pose
from wbc.wholebody import native

REQUIRED = os.environ.get("L1WBC_REQUIRE_COMPILED") == "1"
pytestmark = pytest.mark.skipif(native.extension() is None and not REQUIRED,
                                reason=f"no compiled tick: {native.active_path()}")


def _twins(name: str, duration: float, overrides: tuple[str, ...] = ()):
    """(compiled stepper, Python stepper, each tick's kinematics, built as it is read)."""
    s = load_scenario(name, [f"duration={duration}", *overrides])
    log = simulate(s, "l1pd")
    robot = models.controller_robot(s)
    from scenarios import build
    alloc = build.allocator(s, controller="l1pd")
    alloc.reset(robot)
    gait, feet = alloc.legged.gait, alloc.legged.feet
    mine, theirs = Stepper(gait, feet, compiled=True), Stepper(gait, feet, compiled=False)
    kins = (robot.kinematics(log.q[k], log.v[k], log.t[k]) for k in range(len(log.t)))
    pose = trunk_pose(log.q[0])
    yaw0 = float(pin.rpy.matrixToRpy(pose.rotation)[2])
    for stepper in (mine, theirs):
        stepper.place(log.q[0][0], log.q[0][1], yaw0, log.q[0][2])
    return mine, theirs, kins


@pytest.mark.parametrize(("name", "duration", "overrides"), [
    ("b1z1-walk-carry", 3.0, ()), ("b1z1-walk-fast", 2.0, ()),
    ("b1z1-gait-switch", 6.0, ()),
    ("b1z1-walk", 3.0, ("gait.kind=crawl", "gait.period=1.0", "gait.duty_factor=0.8"))])
def test_the_compiled_step_is_the_python_steppers(name: str, duration: float,
                                                  overrides: tuple[str, ...]) -> None:
    mine, theirs, kins = _twins(name, duration, overrides)
    assert mine._step is None  # (built at the first update)
    swinging = ticks = 0
    for kin in kins:
        ticks += 1
        q, v, t = kin.q, kin.v, kin.t
        xy, vxy = q[:2], trunk_pose(q).rotation.dot(v[:3])[:2]
        stance, targets = mine.update(kin, t, xy, vxy)
        their_stance, their_targets = theirs.update(kin, t, xy, vxy)
        np.testing.assert_array_equal(stance, their_stance)
        assert targets.keys() == their_targets.keys()
        for i, target in targets.items():
            np.testing.assert_array_equal(target, their_targets[i])  # bit for bit
        swinging += len(targets)
    assert mine._step is not None and theirs._step is None
    assert mine._touchdown == theirs._touchdown
    assert mine.early_touchdowns == theirs.early_touchdowns
    assert mine.switches_done == theirs.switches_done
    np.testing.assert_array_equal(mine._early, theirs._early)
    assert swinging > 0.2 * ticks  # the swing targets were compared
    assert mine.compiled_updates > 0.6 * ticks and theirs.compiled_updates == 0
    if name == "b1z1-gait-switch":
        assert len(theirs.switches_done) >= 1 and theirs.early_touchdowns > 0


def test_each_event_is_the_python_codes() -> None:
    """A foot lifting off: the step writes nothing and says so (None); a foot swinging
    with no trajectory yet: the same."""
    from wbc.wholebody.native import extension
    step = extension().GaitStep(2, 0, [0.0, 0.0], 100.0, 10.0, 0.8, 5e-4)
    positions = np.zeros((2, 3))
    offsets = np.array([0.0, 0.5])
    previous = np.array([True, True])
    early_before = step.early.copy()
    # foot 1 at phase 0.6 >= duty 0.5: lifts off -> an event
    assert step.step(0.1, 0.1, 1.0, offsets, 0.5, previous, positions, positions) is None
    np.testing.assert_array_equal(step.early, early_before)
    # foot 1 already swinging, no trajectory -> an event
    previous = np.array([True, False])
    assert step.step(0.1, 0.1, 1.0, offsets, 0.5, previous, positions, positions) is None
    step.swings[1] = [0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.05, 0.5, 0.0]
    stance, targets, landings, landed = step.step(0.1, 0.1, 1.0, offsets, 0.5, previous,
                                                  positions, positions)
    np.testing.assert_array_equal(stance, [True, False])
    assert landings == 0 and landed == 0
    assert np.isnan(targets[0]).all() and np.isfinite(targets[1]).all()
    # s = 0.2 of the swing: a_ref + kp p_ref + kd v_ref along the 0.1 m travel
    blend, blend_v, blend_a = 0.2**3 * 7.24, 30 * 0.2**2 * 0.8**2 / 0.5, \
        60 * 0.2 * 0.8 * 0.6 / 0.25
    assert math.isclose(targets[1][0], (blend_a + 100.0 * blend + 10.0 * blend_v) * 0.1,
                        rel_tol=1e-12)

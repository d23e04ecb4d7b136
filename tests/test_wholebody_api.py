"""Tasks and contacts added by name to the whole-body QP: a new task class (the example's
LevelToolTask) and a 6-D contact type (SurfaceContact) need no edit of the formulation."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from examples.level_tool import LevelToolTask
from scenarios import build, models
from scenarios.build import load_scenario
from scenarios.runner import simulate
from wbc.qp.problem import TickContext
from wbc.qp.solvers import ProxsuiteSolver
from wbc.wholebody import (
    AccelerationTargetTask,
    PointContact,
    SurfaceContact,
    WholeBodyAllocator,
    WholeBodyFormulation,
)


def _standing(name: str = "b1z1-reach"):
    s = load_scenario(name)
    robot = models.controller_robot(s)
    q0 = models.initial_configuration(s)
    return s, robot, q0


def test_a_surface_contact_brings_six_force_entries_and_its_own_constraints() -> None:
    _, robot, q0 = _standing()
    kin = robot.kinematics(q0, np.zeros(robot.model.nv))
    form = WholeBodyFormulation(robot, robot.effort_limit)
    feet = robot.contact_frames
    for frame in feet[:3]:
        form.add_contact(frame, PointContact(frame))
    sole = form.add_contact(feet[3], SurfaceContact(feet[3], length=0.1, width=0.06))
    form.add_task("posture", AccelerationTargetTask(np.arange(robot.model.nv)), 1.0)
    nv = robot.model.nv
    assert form.layout.size == nv + 3 * 3 + 6 and sole.force_slice == slice(nv + 9, nv + 15)
    ctx = TickContext(robot=robot, kin=kin, force=np.zeros(robot.task_dim),
                      mass_matrix=kin.mass_matrix(), nonlinear_effects=kin.nonlinear_effects())
    form.dynamics.update(ctx)
    qp = form.build(ctx)
    assert qp.n_eq == 6 + 9 + 6 and qp.n_in == robot.na + 3 * 4 + 8
    result = ProxsuiteSolver().solve(qp)
    assert result.success
    a, f = result.x[:nv], result.x[nv:]
    jacobians = np.vstack([c.jacobian(kin) for c in form.contacts])
    # the free flyer's rows of M a + h = J_c^T f, and the sole does not accelerate
    np.testing.assert_allclose((kin.mass_matrix() @ a + kin.nonlinear_effects()
                                - jacobians.T @ f)[:6], 0.0, atol=1e-6)
    np.testing.assert_allclose(sole.jacobian(kin) @ a + sole.bias(kin), 0.0, atol=1e-6)
    wrench = f[9:]  # the sole's centre of pressure lies in the sole
    assert abs(wrench[3]) <= 0.03 * wrench[2] + 1e-6 and abs(wrench[4]) <= 0.05 * wrench[2] + 1e-6
    form.remove_contact(feet[3])
    form.dynamics.update(ctx)  # a new layout: new equations of motion
    assert form.layout.size == nv + 9 and form.build(ctx).n_eq == 6 + 9


def test_tasks_are_added_removed_and_reweighted_by_name() -> None:
    _, robot, _ = _standing()
    form = WholeBodyFormulation(robot, robot.effort_limit)
    task = form.add_task("posture", AccelerationTargetTask(robot.actuated), 1.0)
    with pytest.raises(ValueError, match="already"):
        form.add_task("posture", AccelerationTargetTask(robot.actuated))
    with pytest.raises(ValueError, match="finite and >= 0"):
        form.set_weight("posture", -1.0)
    form.set_weight("posture", 3.0)
    assert form.weight("posture") == 3.0 and form.task("posture") is task
    form.remove_task("posture")
    assert form.task_names == ()
    with pytest.raises(KeyError, match="no task"):
        form.remove_task("posture")


def test_the_examples_level_task_holds_the_tool_level_in_a_run() -> None:
    s, _, _ = _standing()
    s = load_scenario("b1z1-reach", ["duration=2.0"])
    plain = simulate(s, "l1pd")

    def with_level(scenario, allocator_name=None, controller=None):
        alloc = original(scenario, allocator_name, controller=controller)
        assert isinstance(alloc, WholeBodyAllocator)
        alloc.add_task("level", LevelToolTask(), weight=1.0)
        return alloc

    original = build.allocator
    build.allocator = with_level
    try:
        level = simulate(s, "l1pd")
    finally:
        build.allocator = original
    assert plain.status == level.status == "ok"
    robot = models.controller_robot(s)

    def tilt(log) -> float:  # the tool's largest rotation from its start [rad]
        start = robot.kinematics(log.q[0], log.v[0]).rotation(robot.ee_frame).copy()
        angles = [np.linalg.norm(pin.log3(
            start.T @ robot.kinematics(q, v).rotation(robot.ee_frame)))
            for q, v in zip(log.q[::50], log.v[::50], strict=True)]
        return float(max(angles))

    assert tilt(level) < 0.5 * tilt(plain)  # the reach tilts the tool; the task holds it
    def tool_error(log) -> float:  # RMS tool position error [m]
        return float(np.sqrt(np.mean(np.sum((log.X[:, 0::2] - log.r) ** 2, axis=1))))

    # measured: tilt 0.128 -> 0.007 rad, tool RMS error 1.7 -> 4.7 mm at weight 1 (the
    # wrist's joints now serve two tasks)
    assert tool_error(level) < 6e-3  # the tool still tracks [m]
    paths = {i["path"] for i in level.qp_info}
    assert "reference" not in paths  # x_ref ignores the user's task: no false shortcut

"""Robots from URDF: kinematics against finite differences, the whole-body QP's identities,
bad input before a run, and the paper's claims on the Z1 rail and the standing B1 + Z1."""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

from robots.library import FEET, PRESETS
from robots.urdf import UrdfRobotSpec, build_urdf_robot
from scenarios.build import load_scenario
from scenarios.metrics import compute_metrics
from scenarios.runner import simulate
from scenarios.schema import ScenarioError
from wbc.wholebody import WholeBodyAllocator

RNG = np.random.default_rng(7)


def robot(name: str, mass: float = 1.5):
    return build_urdf_robot(PRESETS[name], mass)


def perturbed(r, q0: np.ndarray, scale: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    q = pin.integrate(r.model, q0, scale * RNG.standard_normal(r.model.nv))
    return q, RNG.standard_normal(r.model.nv)


@pytest.mark.parametrize("name", ["z1-rail", "b1z1"])
def test_frame_jacobians_and_bias_accelerations_match_finite_differences(name: str) -> None:
    r, q0 = robot(name)
    q, v = perturbed(r, q0)
    eps = 1e-6
    for frame in ("tool", *r.contact_frames):
        kin = r.kinematics(q, v)
        jac, vel, bias = kin.jacobian(frame), kin.velocity(frame), kin.bias_acceleration(frame)
        task_jacobian = kin.task.jacobian
        fd = np.column_stack([
            (r.kinematics(pin.integrate(r.model, q, eps * e), v).position(frame)
             - r.kinematics(pin.integrate(r.model, q, -eps * e), v).position(frame)) / (2 * eps)
            for e in np.eye(r.model.nv)])
        np.testing.assert_allclose(jac, fd, atol=1e-7, err_msg=frame)
        np.testing.assert_allclose(vel, jac @ v, atol=1e-12)
        # Jdot v: d/dt (J(q(t)) v) along q' = v, plus the classical (no-acceleration) term
        h = 1e-6
        ahead = r.kinematics(pin.integrate(r.model, q, h * v), v).velocity(frame)
        behind = r.kinematics(pin.integrate(r.model, q, -h * v), v).velocity(frame)
        np.testing.assert_allclose(bias, (ahead - behind) / (2 * h), atol=1e-5, err_msg=frame)
        if frame == "tool":
            np.testing.assert_allclose(task_jacobian, jac, atol=0)
    with pytest.raises(RuntimeError, match="stale"):
        kin.position("tool")  # an older pass refuses to read buffers a newer one wrote


def _allocate(name: str, force: np.ndarray):
    r, q0 = robot(name)
    alloc = WholeBodyAllocator()
    alloc.reset(r)
    v = 0.05 * RNG.standard_normal(r.model.nv)
    kin = r.kinematics(q0, v)
    result = alloc.allocate(force, kin)
    return r, kin, alloc, result


@pytest.mark.parametrize("name", ["z1-rail", "b1z1"])
def test_qp_wbc_gives_the_tool_exactly_the_papers_mapping(name: str) -> None:
    force = np.array([3.0, -2.0, 16.0])  # N: well inside every limit
    r, kin, alloc, result = _allocate(name, force)
    assert not result.info["fallback"] and not result.saturated
    x = alloc.last_solution.x
    blocks = alloc.blocks(x)
    cols = r.manipulator
    m, h = kin.mass_matrix(), kin.nonlinear_effects()
    j = kin.task.jacobian
    m_mm, j_m = m[np.ix_(cols, cols)], j[:, cols]
    paper = j_m @ np.linalg.solve(m_mm, j_m.T @ force - h[cols]) + kin.task.bias_acceleration
    tool = j @ blocks["a"] + kin.task.bias_acceleration
    np.testing.assert_allclose(tool, paper, atol=1e-6 * max(1.0, np.abs(paper).max()))
    np.testing.assert_allclose(result.applied_force, force, atol=1e-5)
    # the equations of motion of the controller's model hold at the solution, with the
    # efforts the allocator returns (they are not QP variables: the unactuated rows are)
    gen = r.selection.T @ result.tau
    for c in alloc.contacts:
        gen = gen + kin.jacobian(c.frame).T @ blocks["f"][3 * c.index:3 * c.index + 3]
    np.testing.assert_allclose(m @ blocks["a"] + h, gen, atol=1e-6)
    if name == "z1-rail":  # fixed base: the plant's own ABA gives the tool that acceleration
        a_plant = pin.aba(r.model, r.model.createData(), kin.q, kin.v, result.tau)
        np.testing.assert_allclose(j @ a_plant + kin.task.bias_acceleration, paper, atol=1e-5)
    else:  # stance feet do not accelerate; forces inside the inscribed friction pyramid
        f = blocks["f"].reshape(-1, 3)
        for c, force_c in zip(alloc.contacts, f, strict=True):
            acc = kin.jacobian(c.frame) @ blocks["a"] + kin.bias_acceleration(c.frame)
            np.testing.assert_allclose(acc, 0.0, atol=1e-6)
            assert force_c[2] >= alloc.gains.min_normal_force - 1e-6
            pyramid = alloc.gains.friction / np.sqrt(2) * force_c[2]
            assert np.abs(force_c[:2]).max() <= pyramid + 1e-6
        # Newton: the feet carry the weight plus the momentum rate of the whole robot
        data = r.model.createData()
        pin.centerOfMass(r.model, data, kin.q, kin.v, blocks["a"])
        weight = r.total_mass() * (np.array([0.0, 0.0, 9.81]) + data.acom[0])
        np.testing.assert_allclose(f.sum(axis=0), weight, atol=1e-6 * np.abs(weight).max())


def test_qp_wbc_clips_to_limits_and_reports_the_force_it_realizes() -> None:
    force = np.array([0.0, 0.0, 2000.0])  # N: far beyond the arm's torque limits
    r, kin, _, result = _allocate("z1-rail", force)
    assert result.saturated and np.all(np.abs(result.tau) <= r.effort_limit + 1e-9)
    assert np.linalg.norm(result.applied_force) < 0.5 * np.linalg.norm(force)


def test_qp_wbc_efforts_at_their_limits_still_satisfy_every_row_of_the_dynamics() -> None:
    """The efforts are no QP variables (they are the actuated rows of the dynamics): where
    the arm's limits bind, the returned efforts must still be those rows, within limits,
    and the trunk's unactuated rows must hold with the same a and f."""
    force = np.array([0.0, 300.0, 2000.0])  # N: far beyond the arm's torque limits
    r, kin, alloc, result = _allocate("b1z1", force)
    assert result.saturated and not result.info["fallback"]
    assert np.all(np.abs(result.tau) <= r.effort_limit + 1e-9)
    blocks = alloc.blocks(alloc.last_solution.x)
    gen = r.selection.T @ result.tau
    for c in alloc.contacts:
        gen = gen + kin.jacobian(c.frame).T @ blocks["f"][3 * c.index:3 * c.index + 3]
    np.testing.assert_allclose(kin.mass_matrix() @ blocks["a"] + kin.nonlinear_effects(), gen,
                               atol=1e-4)
    bound = np.abs(result.tau) >= r.effort_limit - 1e-6
    assert bound[r.manipulator - 6].any()  # an arm joint is at its limit


def test_the_effort_terms_refuse_equations_of_motion_of_another_tick() -> None:
    r, kin, alloc, _ = _allocate("b1z1", np.array([3.0, -2.0, 16.0]))
    ctx = alloc.context
    later = r.kinematics(kin.q, kin.v)  # a new tick whose prepare has not run
    ctx.kin = later
    with pytest.raises(RuntimeError, match="not updated for this tick"):
        alloc._form.build(ctx)


def test_bad_robot_input_is_one_error_naming_the_key() -> None:
    with pytest.raises(ScenarioError, match="robot.tool_frame.*did you mean 'gripperStator'"):
        load_scenario("z1-rail-reach", ["robot.tool_frame=gripperStatr"])
    with pytest.raises(ScenarioError, match="command.delta.*out of reach"):
        load_scenario("z1-rail-reach", ["command.delta=[0.0, 0.0, 1.5]"])
    with pytest.raises(ScenarioError, match="plant.effort_limit.*7 entries"):
        load_scenario("z1-rail-reach", ["plant.effort_limit=[10.0, 10.0]"])
    with pytest.raises(ScenarioError, match="controller.allocator.*cannot balance"):
        load_scenario("b1z1-reach", ["controller.allocator=jt"])
    # the value named is the pose the user gave, not the URDF's path
    pose = "robot.keyframe = 'standing_with_arm_up'"
    with pytest.raises(ScenarioError, match=f"{pose}.*does not stand"):
        spec = PRESETS["b1z1"]
        raise_from_build(UrdfRobotSpec(**{**spec.__dict__, "contact_frames": (*FEET, "link06")}))


def raise_from_build(spec: UrdfRobotSpec) -> None:
    from robots.errors import ConfigError

    try:
        build_urdf_robot(spec, 1.5)
    except ConfigError as exc:
        raise ScenarioError(exc.key, exc.value, exc.reason) from None


@functools.cache  # tests share runs with the same arguments
def _run(name: str, controller: str, *overrides: str) -> dict:
    s = load_scenario(name, list(overrides))
    log = simulate(s, controller)
    assert log.status == "ok", log.message
    limit = np.asarray(log.meta["effort_limit"])
    assert np.all(np.abs(log.tau) <= limit + 1e-9)  # what reached the actuators
    return compute_metrics(log)


def test_z1_rail_l1pd_holds_its_accuracy_under_the_doubled_mass() -> None:
    reach = _run("z1-rail-reach", "l1pd")
    mass = _run("z1-rail-mass", "l1pd")
    pd_mass = _run("z1-rail-mass", "pd")
    assert mass["ss_error_norm_mm"] <= 2.0 * reach["ss_error_norm_mm"]
    assert pd_mass["ss_error_norm_mm"] >= 3.0 * mass["ss_error_norm_mm"]
    assert mass["qp_failures"] == 0


def test_b1z1_stands_and_l1pd_beats_pd_under_the_doubled_mass() -> None:
    short = "duration=6.0"  # ramp ends at 3 s; the steady window is the last 2 s
    reach = _run("b1z1-reach", "l1pd", short)
    mass = _run("b1z1-mass", "l1pd", short)
    pd_mass = _run("b1z1-mass", "pd", short)
    for m in (reach, mass, pd_mass):
        assert m["max_slip_mm"] < 5.0 and m["lift_offs"] == 0 and m["qp_failures"] == 0
        assert m["min_normal_force_n"] > 0.0
    assert mass["ss_error_norm_mm"] <= 2.0 * reach["ss_error_norm_mm"]
    assert pd_mass["ss_error_norm_mm"] >= 3.0 * mass["ss_error_norm_mm"]


def test_a_push_beyond_friction_stops_the_run_with_its_time_and_keeps_the_data() -> None:
    s = load_scenario("b1z1-push", ["duration=1.5", "disturbance.amplitude=3000.0",
                                    "disturbance.frequency=0.25"])
    log = simulate(s, "l1pd")
    # five times the robot's weight throws it off its feet: it slips, falls or (all feet in
    # the air, joints spinning) leaves the plausible envelope; any of them stops the run
    assert log.status in ("fell", "diverged") and " at t = " in log.message
    stopped = float(log.message.split(" at t = ")[1].split(" s")[0])
    assert 0.0 < stopped < 1.5 and len(log.t) == round(stopped / 1e-3) + 1
    assert np.isfinite(log.q).all()
    metrics = compute_metrics(log)
    assert metrics["status"] == log.status and metrics["ss_error_mm"][0] is None or np.isnan(
        metrics["ss_error_mm"][0])


def test_l1pd_holds_still_under_the_sway_and_the_push_without_slipping() -> None:
    hold = "duration=5.0"  # the steady window [3, 5] s lies after the (empty) ramp's end
    reach = _run("b1z1-reach", "l1pd", "duration=6.0")
    for name in ("b1z1-sway", "b1z1-push"):
        m = _run(name, "l1pd", hold)
        assert m["ss_error_norm_mm"] <= 2.0 * reach["ss_error_norm_mm"], name
        assert m["max_slip_mm"] < 5.0 and m["lift_offs"] == 0 and m["qp_failures"] == 0, name
        assert m["friction_violations"] == 0, name
    rail = _run("z1-rail-reach", "l1pd")
    push = _run("z1-rail-push", "l1pd")
    assert push["ss_error_norm_mm"] <= 2.0 * rail["ss_error_norm_mm"]


def test_the_manipulator_is_the_chain_that_carries_the_tool() -> None:
    rail, _ = robot("z1-rail")
    legged, _ = robot("b1z1")
    np.testing.assert_array_equal(rail.manipulator, np.arange(7))  # rail + 6 arm joints
    np.testing.assert_array_equal(legged.manipulator, np.arange(18, 24))  # the arm only
    assert [legged.actuated_joint_names[i - 6] for i in legged.manipulator] == [
        f"joint{k}" for k in range(1, 7)]

"""Velocity commands (``[[gait.velocity]]``) and the trunk path they integrate to.

* the path is the command's integral: position and heading agree with an ODE solver to
  1e-9, its velocities and accelerations with finite differences of itself;
* the schedule means what the reference says: zero before the first keyframe, linear
  between keyframes, held after the last, a step where two share a time; ``gait.speed``
  is one keyframe, and its path the old drift ``speed (t - start)`` exactly;
* a trunk exactly on a turning path is asked for the path's own acceleration (the PD's
  feed-forward; no error terms), and one off it is pulled back;
* the MPC weighs position along the reference's heading: a problem turned by psi about the
  vertical, solved with heading psi, gives the turned forces of the unturned problem;
* a tool command carried along the path keeps its offset from the trunk as the trunk
  turns, with the carried velocity the derivative of the carried position;
* bad schedules are refused naming the entry.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from robots.errors import ConfigError
from scenarios.build import RampCommand
from scenarios.tool_command import PathCommand
from wbc.legged.gait_plan import GaitPlan
from wbc.legged.mpc import ConvexMPC, MPCSettings
from wbc.legged.trunk import TrunkSway, TrunkTracker
from wbc.legged.velocity import PlacedPath, TrunkPath, VelocityKeyframe

K = VelocityKeyframe
SCHEDULE = (K(0.5), K(1.5, forward=1.0, lateral=0.2, yaw_rate=0.6),
            K(3.0, forward=1.0, lateral=0.2, yaw_rate=0.6), K(3.0, forward=0.3, yaw_rate=-0.5),
            K(4.2, lateral=0.3))
"""Ramps, a hold, a step (two keyframes at 3 s) and a hold after the last keyframe."""


def _commanded(t: float) -> np.ndarray:
    """The schedule's twist at t by its definition (zero before, linear between, held)."""
    frames = SCHEDULE
    if t < frames[0].time:
        return np.zeros(3)
    for a, b in zip(frames, frames[1:], strict=False):
        if a.time <= t < b.time:
            f = (t - a.time) / (b.time - a.time)
            return np.array([a.forward + f * (b.forward - a.forward),
                             a.lateral + f * (b.lateral - a.lateral),
                             a.yaw_rate + f * (b.yaw_rate - a.yaw_rate)])
    last = frames[-1]
    return np.array([last.forward, last.lateral, last.yaw_rate])


def test_the_path_is_the_integral_of_the_command() -> None:
    path = TrunkPath(SCHEDULE)

    def rate(t: float, state: np.ndarray) -> list[float]:
        forward, lateral, yaw_rate = _commanded(t)
        c, s = math.cos(state[2]), math.sin(state[2])
        return [c * forward - s * lateral, s * forward + c * lateral, yaw_rate]

    times = np.linspace(0.0, 6.0, 121)
    exact = solve_ivp(rate, (0.0, 6.0), [0.0, 0.0, 0.0], t_eval=times, rtol=1e-12,
                      atol=1e-13, max_step=0.005).y.T
    ours = np.array([[p.x, p.y, p.yaw] for p in map(path.at, times)])
    np.testing.assert_allclose(ours, exact, rtol=0, atol=1e-9)
    # the twist it reports is the command's, turned into the start frame
    for t in (0.2, 1.0, 2.0, 3.5, 5.0):
        p, (forward, lateral, yaw_rate) = path.at(t), _commanded(t)
        c, s = math.cos(p.yaw), math.sin(p.yaw)
        np.testing.assert_allclose([p.vx, p.vy, p.yaw_rate],
                                   [c * forward - s * lateral, s * forward + c * lateral,
                                    yaw_rate], atol=1e-15)


@pytest.mark.parametrize("t", [0.9, 2.2, 3.6, 5.0])
def test_the_paths_derivatives_are_its_finite_differences(t: float) -> None:
    path, h = TrunkPath(SCHEDULE), 1e-6
    before, now, after = path.at(t - h), path.at(t), path.at(t + h)
    for value, rate in (("x", "vx"), ("y", "vy"), ("yaw", "yaw_rate"), ("vx", "ax"),
                        ("vy", "ay"), ("yaw_rate", "yaw_acceleration")):
        difference = (getattr(after, value) - getattr(before, value)) / (2 * h)
        assert getattr(now, rate) == pytest.approx(difference, abs=1e-7), rate


def test_the_schedule_holds_steps_and_starts_from_rest() -> None:
    path = TrunkPath(SCHEDULE)
    early = path.at(0.4)
    assert (early.x, early.y, early.yaw, early.vx, early.yaw_rate) == (0.0,) * 5
    before, after = path.at(3.0 - 1e-12), path.at(3.0)  # the step at 3 s
    assert before.yaw_rate == pytest.approx(0.6) and after.yaw_rate == -0.5
    late, later = path.at(10.0), path.at(20.0)  # held: a straight line to the left
    assert later.yaw == late.yaw
    assert math.hypot(later.x - late.x, later.y - late.y) == pytest.approx(3.0, abs=1e-12)


def test_speed_is_one_keyframe_and_its_path_the_old_drift_exactly() -> None:
    plan = GaitPlan(kind="trot", speed=0.3, start_time=0.5)
    assert plan.keyframes == (K(0.5, forward=0.3),)
    for t in (0.0, 0.5, 0.7312, 4.0):
        point = plan.path.at(t)
        assert point.x == 0.3 * max(t - 0.5, 0.0) and point.y == 0.0 and point.yaw == 0.0
        assert point.vx == (0.3 if t >= 0.5 else 0.0)


def _on_path(path: PlacedPath, start: pin.SE3, t: float) -> tuple[np.ndarray, np.ndarray]:
    """q[:7] and v[:6] of a trunk exactly on its reference at time t."""
    p = path.at(t)
    turn = p.yaw - path.yaw0
    rotation = pin.rpy.rpyToMatrix(0.0, 0.0, turn) @ start.rotation
    q = np.concatenate([[p.x, p.y, start.translation[2]],
                        pin.Quaternion(rotation).coeffs()])
    v_world, omega_world = np.array([p.vx, p.vy, 0.0]), np.array([0.0, 0.0, p.yaw_rate])
    return q, np.concatenate([rotation.T @ v_world, rotation.T @ omega_world])


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_a_trunk_on_a_turning_path_is_asked_for_the_paths_acceleration(compiled) -> None:
    start = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.4), np.array([0.2, -0.1, 0.5]))
    path = PlacedPath(TrunkPath(SCHEDULE), 0.2, -0.1, 0.4)
    tracker = TrunkTracker(start, TrunkSway(), 400.0, 40.0, path, compiled=compiled)
    for t in (1.0, 2.0, 3.5, 5.0):
        q, v = _on_path(path, start, t)
        pose = pin.XYZQUATToSE3(q)
        a = tracker.acceleration(pose, v, t, q)
        p, rotation = path.at(t), pose.rotation
        classical = rotation @ (a[:3] + np.cross(v[3:], v[:3]))  # back to world, classical
        np.testing.assert_allclose(classical, [p.ax, p.ay, 0.0], atol=1e-9)
        np.testing.assert_allclose(rotation @ a[3:], [0.0, 0.0, p.yaw_acceleration],
                                   atol=1e-9)
    q, v = _on_path(path, start, 2.0)  # 1 cm behind on its left, yawed 0.01 rad less
    off = pin.XYZQUATToSE3(q)
    off = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, -0.01) @ off.rotation,
                  off.translation + [0.0, 0.01, 0.0])
    q_off = np.concatenate([off.translation, pin.Quaternion(off.rotation).coeffs()])
    a_on = tracker.acceleration(pin.XYZQUATToSE3(q), v, 2.0, q)
    a_off = tracker.acceleration(off, v, 2.0, q_off)
    pull = off.rotation @ a_off[:3] - pin.XYZQUATToSE3(q).rotation @ a_on[:3]
    assert pull[1] == pytest.approx(-400.0 * 0.01, rel=0.05)  # back to the right
    assert (off.rotation @ a_off[3:])[2] > 3.0  # turned back counter-clockwise


def test_the_mpc_weighs_position_along_the_references_heading() -> None:
    settings = MPCSettings(enabled=True, horizon=6, position_weight=[0.0, 50.0, 100.0])
    # a wide cone and loose bounds: none binds, so the optimum turns with the problem
    pyramid = np.array([[1, 0, -50.0], [-1, 0, -50.0], [0, 1, -50.0], [0, -1, -50.0]])
    bounds = (np.array([-np.inf, -np.inf, -1e4]), np.array([np.inf, np.inf, 1e4]))
    rng = np.random.default_rng(3)
    mass, inertia = 60.0, np.diag([1.5, 4.0, 4.5])
    feet = np.tile(np.array([[0.3, 0.2, -0.5], [0.3, -0.2, -0.5], [-0.3, 0.2, -0.5],
                             [-0.3, -0.2, -0.5]]), (settings.horizon, 1, 1))
    stance = np.ones((settings.horizon, 4), bool)
    x0 = np.concatenate([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5], 0.02 * rng.standard_normal(6)])
    reference = np.tile(np.concatenate([[0.0, 0.0, 0.0], [0.05, 0.02, 0.5], np.zeros(3),
                                        [0.1, 0.0, 0.0]]), (settings.horizon, 1))
    plain = ConvexMPC(settings, 4, pyramid, bounds).plan(x0, reference, feet, stance, mass,
                                                          inertia)
    psi = 0.7
    rz = pin.rpy.rpyToMatrix(0.0, 0.0, psi)
    blocks = np.kron(np.eye(4), rz)  # every 3-vector of the state turned by psi
    x_turned, ref_turned = blocks @ x0, reference @ blocks.T
    x_turned[0:3], ref_turned[:, 0:3] = x0[0:3] + [0, 0, psi], reference[:, 0:3] + [0, 0, psi]
    x_turned[6:9], ref_turned[:, 6:9] = rz @ x0[6:9], reference[:, 6:9] @ rz.T
    turned = ConvexMPC(settings, 4, pyramid, bounds).plan(
        x_turned, ref_turned, feet @ rz.T, stance, mass, rz @ inertia @ rz.T, heading=psi)
    assert plain.success and turned.success
    np.testing.assert_allclose(turned.forces, plain.forces @ rz.T, atol=1e-3)
    # without the heading, the zero weight on x stays on the world's x: another plan
    world = ConvexMPC(settings, 4, pyramid, bounds).plan(
        x_turned, ref_turned, feet @ rz.T, stance, mass, rz @ inertia @ rz.T)
    assert np.abs(world.forces - plain.forces @ rz.T).max() > 0.1


def test_a_tool_command_carried_along_the_path_turns_with_the_trunk() -> None:
    path = PlacedPath(TrunkPath((K(0.0, yaw_rate=math.pi / 2),)), 1.0, 2.0, 0.0)  # 90 deg/s
    ramp = RampCommand(np.array([1.5, 2.0, 0.4]), np.zeros(3), 0.0, 0.0)  # 0.5 m ahead
    command = PathCommand(ramp, path)
    after_a_second = command(1.0)
    np.testing.assert_allclose(after_a_second.position, [1.0, 2.5, 0.4], atol=1e-12)
    np.testing.assert_allclose(after_a_second.velocity, [-0.5 * math.pi / 2, 0.0, 0.0],
                               atol=1e-12)
    moving = PathCommand(RampCommand(np.array([1.5, 2.0, 0.4]), np.array([0.1, 0.0, 0.05]),
                                     0.2, 1.2), PlacedPath(TrunkPath(SCHEDULE), 1.0, 2.0, 0.3))
    times = np.array([0.7, 1.0, 2.0, 3.4])
    positions, velocities = moving.trajectory(times)
    h = 1e-6
    for j, t in enumerate(times):
        np.testing.assert_allclose(positions[j], moving(t).position, atol=1e-15)
        derivative = (moving(t + h).position - moving(t - h).position) / (2 * h)
        np.testing.assert_allclose(velocities[j], derivative, atol=1e-7)


@pytest.mark.parametrize(("plan", "key"), [
    (GaitPlan(kind="trot", speed=0.3, velocity=[K(0.5, forward=0.3)]), "gait.velocity"),
    (GaitPlan(kind="stand", velocity=[K(0.5, forward=0.3)]), "gait.velocity"),
    (GaitPlan(kind="trot", velocity=[K(1.0), K(0.5)]), "gait.velocity[1].time"),
    (GaitPlan(kind="trot", velocity=[K(-1.0)]), "gait.velocity[0].time"),
    (GaitPlan(kind="trot", velocity=[K(0.5, forward=1.4, lateral=0.8)]), "gait.velocity[0]"),
    (GaitPlan(kind="trot", velocity=[K(0.5, yaw_rate=2.5)]), "gait.velocity[0].yaw_rate"),
    (GaitPlan(kind="trot", period=0.5, velocity=[K(0.5, forward=1.0)]), "gait.velocity[0]"),
    (GaitPlan(kind="trot", velocity=[K(0.5, forward=math.nan)]), "gait.velocity[0]"),
])
def test_bad_schedules_are_refused_naming_the_entry(plan: GaitPlan, key: str) -> None:
    with pytest.raises(ConfigError) as error:
        plan.check()
    assert error.value.key == key


"""The convex force MPC (wbc.legged.mpc) and the gait horizon it is planned on.

* the condensed prediction X = Gamma U + x_free equals stepping the single-rigid-body
  dynamics one step at a time (the exact discretization of its double integrators);
* standing on four feet at the reference, the plan carries the weight with no net moment,
  and an extra wrench on the body is carried as well;
* every planned force lies in its friction pyramid and normal bounds, swing feet get none;
* bad settings are refused with the key named;
* the gait's horizon gives the schedule, keeps standing feet where they are and lands a
  swinging foot on its planned touchdown point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robots.errors import ConfigError
from wbc.legged.gait_plan import GaitPlan
from wbc.legged.mpc import GRAVITY, ConvexMPC, MPCSettings, cross_matrix
from wbc.legged.stepping import Stepper
from wbc.wholebody.contacts import PointContact

MASS = 62.0
INERTIA = np.array([[2.0, 0.1, 0.05], [0.1, 5.0, 0.0], [0.05, 0.0, 6.0]])
FEET = np.array([[0.35, 0.2, -0.48], [0.35, -0.2, -0.48], [-0.35, 0.2, -0.48],
                 [-0.35, -0.2, -0.48]])  # relative to the CoM [m]


def _mpc(**changes) -> ConvexMPC:
    foot = PointContact("foot", friction=0.6, min_normal_force=10.0, max_normal_force=1500.0)
    return ConvexMPC(MPCSettings(enabled=True, **changes), 4, foot.pyramid, foot.stance_bounds)


def _step(x: np.ndarray, forces: np.ndarray, feet: np.ndarray, dt: float,
          wrench: np.ndarray, yaw: float) -> np.ndarray:
    """One step of the single-rigid-body model, written out (the reference); ``yaw`` is
    the one held over the horizon."""
    moment = sum(np.cross(r, f) for r, f in zip(feet, forces, strict=True)) + wrench[3:]
    alpha = np.linalg.solve(INERTIA, moment)
    acc = forces.sum(axis=0) / MASS + GRAVITY + wrench[:3] / MASS
    rz_t = np.array([[math.cos(yaw), math.sin(yaw), 0.0], [-math.sin(yaw), math.cos(yaw), 0.0],
                     [0.0, 0.0, 1.0]])
    out = x.copy()
    out[0:3] = x[0:3] + dt * rz_t @ x[6:9] + 0.5 * dt * dt * rz_t @ alpha
    out[3:6] = x[3:6] + dt * x[9:12] + 0.5 * dt * dt * acc
    out[6:9] = x[6:9] + dt * alpha
    out[9:12] = x[9:12] + dt * acc
    return out


def test_cross_matrix_is_the_cross_product() -> None:
    rng = np.random.default_rng(0)
    r, f = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    np.testing.assert_allclose(np.einsum("kab,kb->ka", cross_matrix(r), f), np.cross(r, f),
                               atol=1e-15)


def test_condensed_prediction_equals_stepping_the_dynamics() -> None:
    mpc = _mpc(horizon=8, step=0.03)
    rng = np.random.default_rng(1)
    x0 = np.concatenate([[0.02, -0.01, 0.3], [0.1, 0.0, 0.45], rng.normal(size=3) * 0.2,
                         rng.normal(size=3) * 0.3])
    feet = FEET[None] + rng.normal(size=(8, 4, 3)) * 0.02  # the feet move along the horizon
    forces = rng.uniform(0.0, 300.0, size=(8, 4, 3))
    wrench = np.array([5.0, -3.0, -150.0, 2.0, -4.0, 1.0])
    gamma, free = mpc.prediction(x0, feet, MASS, INERTIA, wrench)
    predicted = (gamma @ forces.reshape(-1) + free).reshape(8, 12)
    x = x0
    for k in range(8):
        x = _step(x, forces[k], feet[k], 0.03, wrench, x0[2])
        np.testing.assert_allclose(predicted[k], x, rtol=1e-12, atol=1e-12)


def test_standing_at_the_reference_the_plan_carries_the_weight_without_moment() -> None:
    mpc = _mpc()
    n = mpc.settings.horizon
    x0 = np.zeros(12)
    x0[5] = 0.48
    reference = np.tile(x0, (n, 1))
    plan = mpc.plan(x0, reference, np.tile(FEET, (n, 1, 1)), np.ones((n, 4), bool), MASS,
                    INERTIA)
    assert plan.success, plan.status
    first = plan.forces[0]
    np.testing.assert_allclose(first.sum(axis=0), -MASS * GRAVITY, atol=0.5)  # [N]
    moment = sum(np.cross(r, f) for r, f in zip(FEET, first, strict=True))
    np.testing.assert_allclose(moment, 0.0, atol=0.2)  # [N m]
    np.testing.assert_allclose(plan.states[-1], x0, atol=1e-3)  # it stays there


def test_an_extra_wrench_on_the_body_is_carried_by_the_feet() -> None:
    mpc = _mpc()
    n = mpc.settings.horizon
    x0 = np.zeros(12)
    x0[5] = 0.48
    load = np.array([0.0, 0.0, -300.0, 0.0, 0.0, 0.0])  # 30 kg the body model does not have
    plan = mpc.plan(x0, np.tile(x0, (n, 1)), np.tile(FEET, (n, 1, 1)),
                    np.ones((n, 4), bool), MASS, INERTIA, load)
    assert plan.success
    np.testing.assert_allclose(plan.forces[0].sum(axis=0)[2], MASS * 9.81 + 300.0, atol=1.0)


def test_planned_forces_respect_the_cone_the_bounds_and_the_swing() -> None:
    mpc = _mpc()
    n = mpc.settings.horizon
    x0 = np.zeros(12)
    x0[5], x0[9], x0[1] = 0.48, 0.4, 0.05  # moving, rolled: the plan has work to do
    reference = np.tile(x0, (n, 1))
    reference[:, 9], reference[:, 1], reference[:, 3] = 0.0, 0.0, 0.1
    stance = np.zeros((n, 4), bool)
    stance[:, [0, 3]] = True  # a trot phase: FL + RR down
    stance[n // 2:] = ~stance[n // 2:]
    plan = mpc.plan(x0, reference, np.tile(FEET, (n, 1, 1)), stance, MASS, INERTIA)
    assert plan.success, plan.status
    f = plan.forces
    assert np.array_equal(f[~stance], np.zeros_like(f[~stance]))
    down = f[stance]
    mu = 0.6 / math.sqrt(2.0)
    tol = 1e-4
    assert (down[:, 2] >= 10.0 - tol).all() and (down[:, 2] <= 1500.0 + tol).all()
    assert (np.abs(down[:, 0]) <= mu * down[:, 2] + tol).all()
    assert (np.abs(down[:, 1]) <= mu * down[:, 2] + tol).all()
    assert np.array_equal(plan.stance, stance)


@pytest.mark.parametrize(("changes", "key"), [
    ({"horizon": 0}, "gait.mpc.horizon"), ({"step": 0.5}, "gait.mpc.step"),
    ({"tracking_weight": -1.0}, "gait.mpc.tracking_weight"),
    ({"force_weight": math.nan}, "gait.mpc.force_weight"),
    ({"position_weight": [1.0, 2.0]}, "gait.mpc.position_weight"),
    ({"velocity_weight": [1.0, -2.0, 0.0]}, "gait.mpc.velocity_weight")])
def test_bad_settings_are_refused_with_the_key_named(changes: dict, key: str) -> None:
    with pytest.raises(ConfigError) as err:
        MPCSettings(enabled=True, **changes).check()
    assert err.value.key == key


class _Feet:
    """Kinematics stand-in: fixed foot positions by frame name (the frames' indices are
    their order; ``robot.frame_id`` and ``points`` as :class:`~robots.kinematics.Kinematics`
    has them)."""

    def __init__(self, positions: dict[str, np.ndarray]) -> None:
        self.positions = positions
        self.robot = self  # (frame_id)
        self._names = list(positions)

    def frame_id(self, frame: str) -> int:
        return self._names.index(frame)

    def position(self, frame: str) -> np.ndarray:
        return self.positions[frame]

    def velocity(self, frame: str) -> np.ndarray:
        return np.zeros(3)

    def points(self, frames: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([self.positions[self._names[f]] for f in frames]),
                np.zeros((len(frames), 3)))


def test_the_horizon_follows_the_schedule_and_lands_a_swing_on_its_touchdown() -> None:
    names = ("FL", "FR", "RL", "RR")
    plan = GaitPlan(kind="trot", period=0.5, duty_factor=0.5, speed=0.2, start_time=0.0)
    stepper = Stepper(plan, names)
    kin = _Feet({n: np.array([x, y, 0.0]) for n, (x, y) in
                 zip(names, [(0.35, 0.2), (0.35, -0.2), (-0.35, 0.2), (-0.35, -0.2)],
                     strict=True)})
    t = 0.1  # FL + RR stand, FR + RL swing (lifted off at t = 0)
    stepper.update(kin, 0.0, np.zeros(2), np.zeros(2))
    stance_now, _ = stepper.update(kin, t, np.zeros(2), np.zeros(2))
    stance, positions = stepper.horizon(kin, t, 10, 0.025)
    starts = t + np.arange(10) * 0.025
    expected = np.array([plan.schedule.in_stance(m) for m in starts])
    assert np.array_equal(stance, expected)
    assert np.array_equal(stance[0], stance_now)
    for i in (0, 3):  # standing until t = 0.25: where they are now
        np.testing.assert_array_equal(positions[starts < 0.25, i],
                                      np.broadcast_to(kin.positions[names[i]], (6, 3)))
    for i in (1, 2):  # landing at t = 0.25 on the touchdown planned at lift-off
        landed = stance[:, i]
        assert landed.any()
        np.testing.assert_allclose(positions[landed, i],
                                   np.broadcast_to(stepper._swings[i].end, (landed.sum(), 3)))


def test_a_foot_that_lands_late_in_its_swing_stands_from_then_on() -> None:
    names = ("FL", "FR", "RL", "RR")
    plan = GaitPlan(kind="trot", period=0.5, duty_factor=0.5, speed=0.0, start_time=0.0)
    stepper = Stepper(plan, names)
    ground = {n: np.array([x, y, 0.0]) for n, (x, y) in
              zip(names, [(0.35, 0.2), (0.35, -0.2), (-0.35, 0.2), (-0.35, -0.2)], strict=True)}
    kin = _Feet(dict(ground))
    stepper.update(kin, 0.0, np.zeros(2), np.zeros(2))  # FR + RL lift off at t = 0
    kin.positions["FR"] = ground["FR"] + [0.0, 0.0, 0.03]  # in the air mid-swing
    kin.positions["RL"] = ground["RL"].copy()  # on the ground mid-swing: not a landing
    stance, _ = stepper.update(kin, 0.1, np.zeros(2), np.zeros(2))
    assert list(stance) == [True, False, False, True]
    kin.positions["FR"] = ground["FR"] + [0.0, 0.0, 1e-4]  # on the ground at 90 % of its swing
    kin.positions["RL"] = ground["RL"] + [0.0, 0.0, 0.003]  # still 3 mm up
    stance, targets = stepper.update(kin, 0.225, np.zeros(2), np.zeros(2))
    assert list(stance) == [True, True, False, True] and 1 not in targets
    assert stepper.early_touchdowns == 1
    kin.positions["FR"] = ground["FR"] + [0.0, 0.0, 0.002]  # it stays down: no second swing
    stance, _ = stepper.update(kin, 0.235, np.zeros(2), np.zeros(2))
    assert stance[1] and stepper._lift_off[1] == 0.0
    horizon, _ = stepper.horizon(kin, 0.235, 10, 0.025)
    assert horizon[:, 1].all()  # the planner sees it standing through its next stance
    stance, _ = stepper.update(kin, 0.26, np.zeros(2), np.zeros(2))  # the schedule's stance
    assert list(stance) == [False, True, True, False] and stepper.early_touchdowns == 1


def _planner_at_rest(*overrides: str):
    """The force planner of b1z1-walk's qp_wbc, on the controller's model at its start
    (latency 0 unless overridden: each plan serves from the tick it is computed at)."""
    from scenarios import build, models
    from scenarios.build import load_scenario
    from wbc.legged.force_plan import ForcePlanner
    from wbc.wholebody import WholeBodyAllocator

    s = load_scenario("b1z1-walk", ("gait.mpc.latency=0", *overrides))
    robot = models.controller_robot(s)
    alloc = build.allocator(s, controller="l1pd")
    assert isinstance(alloc, WholeBodyAllocator)
    alloc.reset(robot)
    q0 = models.initial_configuration(s)
    kin = robot.kinematics(q0, np.zeros(robot.model.nv), 0.0)
    assert isinstance(alloc.force_planner, ForcePlanner)
    return alloc, kin


def test_the_force_planner_carries_the_robot_standing_off_centre() -> None:
    import pinocchio as pin

    alloc, kin = _planner_at_rest()
    planner, robot = alloc.force_planner, kin.robot
    alloc.allocate(np.zeros(3), kin)  # one tick: the stepper, the references, the plan
    assert planner.solves == 1 and planner.failures == 0
    forces = np.array([c.target for c in alloc.contacts])
    weight = pin.computeTotalMass(robot.model) * 9.81
    np.testing.assert_allclose(forces.sum(axis=0), [0.0, 0.0, weight], atol=2.0)
    # the B1 + Z1's CoM is not above the middle of its feet: a static split, not an equal one
    com = pin.centerOfMass(robot.model, robot.model.createData(), kin.q)
    feet = np.array([kin.position(f) for f in robot.contact_frames])
    moment = sum(np.cross(p - com, f) for p, f in zip(feet, forces, strict=True))
    np.testing.assert_allclose(moment, 0.0, atol=2.0)  # [N m]
    assert np.ptp(forces[:, 2]) > 10.0  # the feet do not share the weight equally
    alloc.allocate(np.zeros(3), robot.kinematics(kin.q, kin.v, 0.001))
    assert planner.solves == 1  # same stance, within the step: the plan serves


def test_the_force_planner_replans_when_the_stance_changes_and_carries_a_wrench() -> None:
    alloc, kin = _planner_at_rest()
    planner = alloc.force_planner
    alloc.allocate(np.zeros(3), kin)  # the first tick sets the trunk reference up
    t, reference = 0.0, alloc.legged.tracker.references
    assert planner.solves == 1
    stance = np.array([True, False, True, True])  # FR leaves the ground
    forces = planner.forces(kin, t, stance, reference).reshape(4, 3)
    assert planner.solves == 2 and np.array_equal(forces[1], np.zeros(3))
    stance[1] = True
    load = np.array([0.0, 0.0, -300.0, 0.0, 0.0, 0.0])  # 30 kg the model does not have
    base = planner.forces(kin, t + 0.03, stance, reference).reshape(4, 3)[:, 2].sum()
    loaded = planner.forces(kin, t + 0.06, stance, reference, load).reshape(4, 3)[:, 2].sum()
    assert loaded - base == pytest.approx(300.0, abs=5.0)

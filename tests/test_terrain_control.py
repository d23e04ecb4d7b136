"""The controller on shaped ground: each foot's forces in the ground's contact frame (the
QP's contacts and the MPC), footholds on the ground, the trunk's reference following it.

* a contact's Jacobian in its frame is R^T J, and back and forth is the identity;
* the MPC standing on a 20 deg slope: with the forces in the ground's frames the plan
  carries the weight and every force lies in the pyramid about the ground's normal; on
  the identity frames it is the flat plan;
* the trunk's terrain offsets on a plane: pitch -atan(rise), the plane's height, zero
  rates standing and the climb rate v tan(pitch) walking;
* a swing lands on the ground's height.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robots.terrain import Slope, frame_of_normal
from tests.test_mpc import FEET, INERTIA, MASS, _mpc
from wbc.legged.terrain_follow import TerrainFollow
from wbc.wholebody.contacts import PointContact, to_contact_axes

PITCH = math.radians(20.0)
PLANE = Slope(start=-100.0, blend=1.0, pitch=PITCH, roll=0.0)  # a plane wherever used


def test_contact_axes_rotate_jacobian_rows_and_back():
    rng = np.random.default_rng(4)
    rotations = [frame_of_normal(n / np.linalg.norm(n)) for n in
                 rng.normal(size=(2, 3)) + [0.0, 0.0, 3.0]]
    jac = rng.normal(size=(12, 18))
    local = to_contact_axes(jac, [rotations[0], None, rotations[1], None], [3, 3, 3, 3])
    np.testing.assert_allclose(local[:3], rotations[0].T @ jac[:3], atol=1e-15)
    assert np.array_equal(local[3:6], jac[3:6]) and np.array_equal(local[9:], jac[9:])
    back = to_contact_axes(local, [rotations[0], None, rotations[1], None], [3, 3, 3, 3],
                           inverse=True)
    np.testing.assert_allclose(back, jac, atol=1e-14)
    assert to_contact_axes(jac, [None] * 4, [3] * 4) is jac  # flat ground: no arithmetic

    class Kin:
        def jacobian(self, frame):
            return jac[:3]

        def bias_acceleration(self, frame):
            return jac[0, :3]

    foot = PointContact("foot")
    foot.rotation = rotations[1]
    np.testing.assert_allclose(foot.jacobian(Kin()), rotations[1].T @ jac[:3], atol=1e-15)
    np.testing.assert_allclose(foot.bias(Kin()), rotations[1].T @ jac[0, :3], atol=1e-15)


def test_mpc_on_a_slope_keeps_each_force_in_the_grounds_pyramid():
    """Standing still on a 20 deg plane (mu 0.6 > tan 20 deg): the weight is carried,
    and every force is inside the pyramid about the normal (in world axes the needed
    force is vertical, 20 deg off the normal: the flat pyramid would not see that)."""
    mpc = _mpc()
    n = mpc.settings.horizon
    x0 = np.zeros(12)
    x0[5] = 0.48
    frames = np.broadcast_to(PLANE.frame(0.0, 0.0), (n, 4, 3, 3))
    plan = mpc.plan(x0, np.tile(x0, (n, 1)), np.tile(FEET, (n, 1, 1)),
                    np.ones((n, 4), bool), MASS, INERTIA, frames=frames)
    assert plan.success, plan.status
    np.testing.assert_allclose(plan.forces[0].sum(axis=0), [0.0, 0.0, MASS * 9.81], atol=0.5)
    local = np.einsum("ab,kia->kib", frames[0, 0], plan.forces)
    mu = 0.6 / math.sqrt(2.0)
    assert (local[..., 2] >= 10.0 - 1e-4).all()
    assert (np.abs(local[..., :2]) <= mu * local[..., 2:] + 1e-4).all()
    np.testing.assert_allclose(local[0, :, 0].sum(), MASS * 9.81 * math.sin(PITCH), rtol=2e-3)
    identity = _mpc().plan(x0, np.tile(x0, (n, 1)), np.tile(FEET, (n, 1, 1)),
                        np.ones((n, 4), bool), MASS, INERTIA,
                        frames=np.broadcast_to(np.eye(3), (n, 4, 3, 3)))
    flat = _mpc().plan(x0, np.tile(x0, (n, 1)), np.tile(FEET, (n, 1, 1)),
                       np.ones((n, 4), bool), MASS, INERTIA)
    np.testing.assert_allclose(identity.forces, flat.forces, rtol=0.0, atol=1e-12)


FOOTPRINT = [(0.3, 0.2), (0.3, -0.2), (-0.3, 0.2), (-0.3, -0.2)]


def test_trunk_follows_a_plane_and_its_climb():
    speed = 0.4

    def path(t):
        return 2.0 + speed * t, 0.5, 0.0

    def footprint(t):
        x, y, _ = path(t)
        return [(x + dx, y + dy) for dx, dy in FOOTPRINT]

    follow = TerrainFollow(PLANE, footprint, path)
    height, angles, rates, accels = follow.at(1.0)
    x, y, _ = path(1.0)
    assert height[0] == pytest.approx(float(PLANE.height(x, y)), abs=1e-12)
    assert angles[1] == pytest.approx(-PITCH, abs=1e-12) and angles[0] == pytest.approx(0.0)
    assert height[1] == pytest.approx(speed * math.tan(PITCH), rel=1e-9)
    assert abs(height[2]) < 1e-6 and np.abs(rates).max() < 1e-9 and np.abs(accels).max() < 1e-6
    side = Slope(start=-100.0, blend=1.0, pitch=0.0, roll=math.radians(10.0))
    turned = TerrainFollow(side, lambda t: [(2.0 + dy, 0.5 - dx) for dx, dy in FOOTPRINT],
                           lambda t: (2.0, 0.5, -math.pi / 2))  # heading -y: downhill left
    _, angles, _, _ = turned.at(0.0)
    assert angles[1] == pytest.approx(math.radians(10.0), abs=1e-12)  # rises behind: nose down
    assert angles[0] == pytest.approx(0.0, abs=1e-12)


def test_swings_and_the_horizon_land_on_the_grounds_height():
    """On the plane, a swing planned at lift-off ends at the ground's height at its
    touchdown point (plus the frame's height above the ground at the start), and so do
    the horizon's later footholds."""
    from tests.test_mpc import _Feet
    from wbc.legged.gait_plan import GaitPlan
    from wbc.legged.stepping import Stepper

    names = ("FL", "FR", "RL", "RR")
    ground = Slope(start=-0.6, blend=0.2, pitch=PITCH, roll=0.0)
    plan = GaitPlan(kind="trot", period=0.5, duty_factor=0.5, speed=0.3, start_time=0.0)
    stepper = Stepper(plan, names, ground)
    start = {n: np.array([x - 0.5, y, float(ground.height(x - 0.5, y)) + 0.02])
             for n, (x, y) in zip(names, FOOTPRINT, strict=True)}  # frames 2 cm up
    kin = _Feet(start)
    stepper.update(kin, 0.0, np.array([-0.5, 0.0]), np.zeros(2))  # FR + RL lift off
    for i in (1, 2):
        end = stepper._swings[i].end
        assert end[2] == pytest.approx(float(ground.height(end[0], end[1])) + 0.02,
                                       abs=1e-15)
    assert stepper._swings[1].end[2] > 0.1  # (FR lands on the slope, RL behind it)
    stance, positions = stepper.horizon(kin, 0.1, 24, 0.025)
    later = positions[-1]
    np.testing.assert_allclose(later[:, 2], ground.height(later[:, 0], later[:, 1]) + 0.02,
                               atol=1e-15)

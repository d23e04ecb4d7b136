"""The trunk PD of a still reference: the extension's one call equals the numpy
formulas (with the gait's drift, with and without the trunk's L1 loop), and the PD pulls
the trunk back: a trunk displaced or rotated from its reference is accelerated towards it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robots.extension import extension
from wbc.legged.trunk import TrunkSway, TrunkTracker
from wbc.legged.trunk_loop import TrunkL1, TrunkLoopGains
from wbc.legged.velocity import PlacedPath, TrunkPath, VelocityKeyframe

START = pin.SE3(pin.rpy.rpyToMatrix(0.01, -0.02, 0.3), np.array([0.1, 0.2, 0.5]))
STRAIGHT = PlacedPath(TrunkPath([VelocityKeyframe(0.0, forward=0.3)]), 0.1, 0.2, 0.3)
TURNING = PlacedPath(TrunkPath([VelocityKeyframe(0.0), VelocityKeyframe(
    0.2, forward=0.5, lateral=-0.1, yaw_rate=0.8)]), 0.1, 0.2, 0.3)
"""A path that ramps up its speed and its turn (the PD's feed-forward terms nonzero)."""


def _tracker(compiled: bool, loop: bool, path=STRAIGHT) -> TrunkTracker:
    trunk_l1 = (TrunkL1(np.array([60.0, 2.0, 5.0]), 400.0, 40.0, TrunkLoopGains(True), 1e-3)
                if loop else None)
    return TrunkTracker(START, TrunkSway(), 400.0, 40.0, path, trunk_l1, compiled)


@pytest.mark.skipif(getattr(extension(), "trunk_pd", None) is None,
                    reason="the extension's trunk PD is not built")
@pytest.mark.parametrize("loop", [False, True])
@pytest.mark.parametrize("path", [STRAIGHT, TURNING], ids=["straight", "turning"])
def test_the_compiled_trunk_pd_equals_numpy(loop: bool, path) -> None:
    compiled, reference = _tracker(True, loop, path), _tracker(False, loop, path)
    assert compiled._compiled_pd is not None and reference._compiled_pd is None
    rng = np.random.default_rng(5)
    for k in range(300):
        q = np.concatenate([START.translation + 0.02 * rng.standard_normal(3),
                            pin.Quaternion(pin.rpy.rpyToMatrix(*(0.05 * rng.standard_normal(3))))
                            .coeffs(), rng.standard_normal(4)])
        v = rng.standard_normal(10)
        pose, t = pin.XYZQUATToSE3(q[:7]), 1e-3 * k
        a, b = compiled.acceleration(pose, v, t, q), reference.acceleration(pose, v, t, q)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * (1 + np.abs(b).max()))
        if loop:  # both loops are told the same realized accelerations
            compiled.loop.observe(a[2:5])
            reference.loop.observe(a[2:5])


def test_the_trunk_pd_pulls_the_trunk_back_to_its_reference() -> None:
    tracker = TrunkTracker(START, TrunkSway(), 400.0, 40.0)  # no drift
    q = np.concatenate([START.translation + [0.0, 0.0, -0.01],
                        pin.Quaternion(START.rotation).coeffs()])
    a = tracker.acceleration(pin.XYZQUATToSE3(q), np.zeros(6), 0.0, q)
    # 1 cm low, at rest: kp * 0.01 up, in the base frame
    np.testing.assert_allclose(START.rotation @ a[:3], [0.0, 0.0, 4.0], atol=1e-12)
    np.testing.assert_allclose(a[3:], 0.0, atol=1e-12)
    rolled = pin.SE3(START.rotation @ pin.rpy.rpyToMatrix(0.02, 0.0, 0.0), START.translation)
    q = np.concatenate([rolled.translation, pin.Quaternion(rolled.rotation).coeffs()])
    a = tracker.acceleration(rolled, np.zeros(6), 0.0, q)
    np.testing.assert_allclose(a[3:], [-400.0 * 0.02, 0.0, 0.0], atol=1e-9)


@pytest.mark.skipif(getattr(extension(), "trunk_state", None) is None,
                    reason="the extension's trunk helpers are not built")
def test_the_compiled_trunk_state_and_realized_acceleration_equal_numpy() -> None:
    """What the trunk's L1 loop measures (height, roll, pitch and their rates) and what it
    is told the solution realizes, from q, v and a in one call each: numpy's numbers."""
    from wbc.legged.trunk import trunk_acceleration, trunk_state

    module, rng = extension(), np.random.default_rng(8)
    for _ in range(300):
        q = np.concatenate([rng.standard_normal(3), pin.Quaternion(pin.rpy.rpyToMatrix(
            *(0.6 * rng.standard_normal(3)))).coeffs(), rng.standard_normal(5)])
        v, a = rng.standard_normal(11), rng.standard_normal(11)
        pose = pin.XYZQUATToSE3(q[:7])
        np.testing.assert_allclose(module.trunk_state(q, v), trunk_state(pose, v),
                                   rtol=0, atol=1e-13)
        np.testing.assert_allclose(module.trunk_acceleration(q, v, a),
                                   trunk_acceleration(pose.rotation, v, a), rtol=0, atol=1e-13)


@pytest.mark.parametrize("sway", [TrunkSway(), TrunkSway(height_amplitude=0.02,
                                                         roll_amplitude_deg=3.0, frequency=0.5)])
def test_the_reference_over_a_horizon_is_the_reference_time_by_time(sway: TrunkSway) -> None:
    """What the force planner reads over its horizon in one call: exactly the reference at
    each time, still or swaying, before and after the gait's drift starts."""
    tracker = TrunkTracker(START, sway, 400.0, 40.0, PlacedPath(TrunkPath([VelocityKeyframe(
        0.05, forward=0.3, yaw_rate=0.4)]), 0.1, 0.2, 0.3))
    times = 0.01 + np.arange(11) * 0.02
    together = tracker.references(times)
    one_by_one = [np.array(part) for part in zip(*map(tracker.reference, times), strict=True)]
    for a, b in zip(together, one_by_one, strict=True):
        assert a.shape == (11, 3)
        np.testing.assert_array_equal(a, b)

"""The gait layer: schedules, swing trajectories, touchdown points, rejected settings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robots.errors import ConfigError
from wbc.legged.gait import SwingTrajectory, check_gait, gait, raibert_touchdown

TIMES = np.linspace(0.0, 3.0, 30001)


def _stance(g) -> np.ndarray:
    return np.array([g.in_stance(t) for t in TIMES])


def test_trot_alternates_diagonal_pairs_with_its_duty_factor() -> None:
    stance = _stance(gait("trot", 0.5))
    fl, fr, rl, rr = stance.T
    assert np.array_equal(fl, rr) and np.array_equal(fr, rl) and not (fl & fr).any()
    np.testing.assert_allclose(stance.mean(axis=0), 0.5, atol=1e-3)
    assert (stance.sum(axis=1) == 2).all()  # always exactly two feet down


def test_crawl_keeps_three_feet_down_and_lifts_them_in_order() -> None:
    stance = _stance(gait("crawl", 1.0))
    assert (stance.sum(axis=1) == 3).all()
    lift_offs = [TIMES[1:][stance[:-1, i] & ~stance[1:, i]][0] for i in range(4)]
    order = [("FL", "FR", "RL", "RR")[i] for i in np.argsort(lift_offs)]
    cycle = ["RL", "FL", "RR", "FR"]
    start = cycle.index(order[0])
    assert order == cycle[start:] + cycle[:start]


def test_standing_never_lifts_a_foot() -> None:
    assert _stance(gait("stand", 0.5)).all()


def test_swing_progress_runs_from_zero_to_one_over_the_swing() -> None:
    g = gait("trot", 0.6)
    progress = np.array([g.swing_progress(t)[1] for t in TIMES[:6001]])  # FR swings first
    swinging = ~np.isnan(progress)
    assert abs(swinging.mean() - 0.5) < 1e-3
    assert progress[swinging].min() >= 0.0 and progress[swinging].max() < 1.0


@settings(max_examples=40, deadline=None)
@given(dx=st.floats(-0.3, 0.3), dy=st.floats(-0.2, 0.2), dz=st.floats(-0.05, 0.05),
       duration=st.floats(0.1, 0.6), height=st.floats(0.02, 0.2))
def test_swing_trajectory_ends_at_rest_and_its_derivatives_are_exact(dx, dy, dz, duration,
                                                                     height) -> None:
    start = np.array([0.3, -0.2, 0.0])
    end = start + [dx, dy, dz]
    swing = SwingTrajectory(start, end, duration, height)
    p0, v0, a0 = swing.at(0.0)
    p1, v1, a1 = swing.at(duration)
    np.testing.assert_allclose(p0, start, atol=1e-15)
    np.testing.assert_allclose(p1, end, atol=1e-12)
    for value in (v0, a0, v1, a1):
        np.testing.assert_allclose(value, 0.0, atol=1e-9)
    mid = swing.at(0.5 * duration)[0]
    assert mid[2] == pytest.approx(0.5 * (start[2] + end[2]) + height, abs=1e-12)
    h = 1e-6 * duration
    for t in np.linspace(0.1, 0.9, 5) * duration:
        (pm, vm, _), (pp, vp, _) = swing.at(t - h), swing.at(t + h)
        _, v, a = swing.at(t)
        np.testing.assert_allclose(v, (pp - pm) / (2 * h), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(a, (vp - vm) / (2 * h), rtol=1e-5, atol=1e-4)


@settings(max_examples=30, deadline=None)
@given(dx=st.floats(-0.3, 0.3), dz=st.floats(-0.05, 0.05), duration=st.floats(0.1, 0.6),
       height=st.floats(0.02, 0.2), t=st.floats(-0.1, 0.7))
def test_swing_target_is_the_pd_on_the_profile(dx, dz, duration, height, t) -> None:
    """The tick's swing acceleration in floats, ``target``, equals a_ref + kp (p_ref - p)
    + kd (v_ref - v) on :meth:`SwingTrajectory.at`'s arrays (clamped times included)."""
    start = np.array([0.3, -0.2, 0.01])
    swing = SwingTrajectory(start, start + [dx, 0.05, dz], duration, height)
    foot, velocity = np.array([0.31, -0.18, 0.05]), np.array([0.4, -0.1, 0.3])
    p_ref, v_ref, a_ref = swing.at(t)
    expected = a_ref + 400.0 * (p_ref - foot) + 40.0 * (v_ref - velocity)
    got = swing.target(t, foot.tolist(), velocity.tolist(), 400.0, 40.0)
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-10)


def test_raibert_lands_under_the_hip_with_its_corrections() -> None:
    """On command, the foot lands under the hip's mid-stance position; a trunk faster than
    commanded steps further ahead by gain x the excess; on a turn, the centripetal step
    (h / 2 g) v x omega points out of the turn."""
    hip, v = np.array([0.3, 0.15]), np.array([0.3, 0.0])
    np.testing.assert_array_equal(raibert_touchdown(hip, v, v), hip)
    faster = raibert_touchdown(hip, v + [0.1, 0.0], v, gain=0.03)
    np.testing.assert_allclose(faster, hip + [0.003, 0.0], atol=1e-15)
    turning = raibert_touchdown(hip, v, v, height=0.5, yaw_rate=0.6)  # to the left
    # v x (0, 0, w) = (0, -v_x w): the foot steps right, out of a left turn
    np.testing.assert_allclose(turning, hip + [0.0, -0.5 / (2 * 9.81) * 0.3 * 0.6],
                               atol=1e-15)


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"kind": "gallop"}, "gait.kind"),
    ({"period": 0.1}, "gait.period"),
    ({"period": 5.0}, "gait.period"),
    ({"duty_factor": 0.4}, "gait.duty_factor"),
    ({"kind": "crawl", "duty_factor": 0.6}, "gait.duty_factor"),
    ({"speed": 1.6}, "gait.speed"),
    ({"speed": 0.5, "period": 1.0}, "gait.speed"),
    ({"step_height": 0.5}, "gait.step_height"),
])
def test_unsupported_settings_are_refused_with_the_key(kwargs: dict, key: str) -> None:
    settings_ = {"kind": "trot", "period": 0.5, "duty_factor": 0.5, "speed": 0.3,
                 "step_height": 0.08} | kwargs
    with pytest.raises(ConfigError) as error:
        check_gait(**settings_)
    assert error.value.key == key

"""qp_force: exactly J^T F when no bound binds; optimal (KKT, brute force) when one does."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robots.planar_arm import planar_arm
from tests.qp_helpers import random_states, state
from wbc.allocation import force_from_efforts
from wbc.qp import QPForceAllocator

ROBOT = planar_arm()
LIMIT = np.array([40.0, 8.0])  # [N, N m]: binds for a good share of the random commands
angles = st.floats(-80.0, 80.0)
forces = st.floats(-300.0, 300.0)


def make(limit=None, solver="proxsuite") -> QPForceAllocator:
    allocator = QPForceAllocator(effort_limit=limit, solver=solver)
    allocator.reset(ROBOT)
    return allocator


ALLOCATOR = make()


@settings(max_examples=150, deadline=None)
@given(theta=angles, x_b=st.floats(-1.0, 1.0), fx=forces, fz=forces)
def test_no_bound_active_gives_exactly_jt(theta, x_b, fx, fz) -> None:
    q, v, kin = state(ROBOT, theta, x_b)
    force = np.array([fx, fz])
    result = ALLOCATOR.allocate(force, kin)
    jt = kin.task.jacobian.T @ force
    assert not result.info["fallback"] and not result.saturated
    np.testing.assert_allclose(result.tau, jt, atol=1e-5 * (1.0 + np.abs(jt).max()))
    np.testing.assert_allclose(result.applied_force, force, atol=1e-5 * (1.0 + abs(force).max()))


def brute_force(kin, force, limit, reg):
    """Enumerate the 3^n active sets of the box QP written out independently."""
    p_map = np.linalg.inv(kin.task.jacobian.T)
    jt = kin.task.jacobian.T @ force
    hess = 2.0 * (p_map.T @ p_map + reg * np.eye(2))
    grad = -2.0 * (p_map.T @ force + reg * jt)
    best, best_cost = None, np.inf
    for active in itertools.product((-1, 0, 1), repeat=2):
        x = np.array(active, float) * limit
        free = [i for i, a in enumerate(active) if a == 0]
        if free:
            fixed = [i for i, a in enumerate(active) if a != 0]
            rhs = -(grad[free] + hess[np.ix_(free, fixed)] @ x[fixed])
            x[free] = np.linalg.solve(hess[np.ix_(free, free)], rhs)
        if (np.abs(x) > limit + 1e-12).any():
            continue
        cost = 0.5 * x @ hess @ x + grad @ x
        if cost < best_cost:
            best, best_cost = x, cost
    return best, hess, grad


def test_active_bounds_are_optimal_kkt_and_brute_force() -> None:
    allocator = make(LIMIT)
    saturated = 0
    for _q, _v, kin, force in random_states(ROBOT, 200, seed=3):
        result = allocator.allocate(force, kin)
        assert not result.info["fallback"]
        tau = result.tau
        assert (np.abs(tau) <= LIMIT).all()  # clipped to the limit exactly
        expected, hess, grad = brute_force(kin, force, LIMIT, allocator.regularization)
        np.testing.assert_allclose(tau, expected, atol=1e-5 * (1.0 + np.abs(expected).max()))
        # KKT: stationarity with sign-correct multipliers on the active bounds
        gradient = hess @ tau + grad
        scale = 1e-4 * (1.0 + np.abs(grad).max())
        for i in range(2):
            if tau[i] >= LIMIT[i] - 1e-6:
                assert gradient[i] <= scale
            elif tau[i] <= -LIMIT[i] + 1e-6:
                assert gradient[i] >= -scale
            else:
                assert abs(gradient[i]) <= scale
        saturated += result.saturated
        # the QP realizes at least as much of the command as clipping J^T F does
        clipped = np.clip(kin.task.jacobian.T @ force, -LIMIT, LIMIT)
        clip_error = np.linalg.norm(force_from_efforts(kin.task.jacobian, clipped) - force)
        assert np.linalg.norm(result.applied_force - force) <= clip_error + 1e-3
        np.testing.assert_allclose(result.applied_force, force_from_efforts(kin.task.jacobian, tau))
    assert saturated > 50  # the check above really exercised active bounds


def test_saturating_command_the_documented_example() -> None:
    """theta = 30 deg, F straight up, arm limited to 8 N m (numbers quoted in the docstring)."""
    q, v, kin = state(ROBOT, 30.0)
    force = np.array([0.0, 100.0])
    result = make(LIMIT).allocate(force, kin)
    clipped = np.clip(kin.task.jacobian.T @ force, -LIMIT, LIMIT)
    clip_force = force_from_efforts(kin.task.jacobian, clipped)
    assert result.saturated and result.tau[1] == pytest.approx(8.0)
    np.testing.assert_allclose(clip_force, [0.0, 30.79], atol=0.01)
    np.testing.assert_allclose(result.applied_force, [29.97, 48.09], atol=0.01)
    assert np.linalg.norm(result.applied_force - force) == pytest.approx(60.0, abs=0.1)
    assert np.linalg.norm(clip_force - force) == pytest.approx(69.2, abs=0.1)
    # weighting x heavily keeps the direction instead (and so recovers clipping here)
    heavy_x = QPForceAllocator(effort_limit=LIMIT, force_weight=np.array([1e4, 1.0]))
    heavy_x.reset(ROBOT)
    np.testing.assert_allclose(heavy_x.allocate(force, kin).applied_force, clip_force,
                               atol=0.05)


@pytest.mark.parametrize("limit", [None, LIMIT])
def test_info_keys_always_present(limit) -> None:
    q, v, kin = state(ROBOT, 10.0)
    info = make(limit).allocate(np.array([5.0, 50.0]), kin).info
    assert {"status", "iterations", "solve_time_s", "objective", "fallback"} <= info.keys()
    assert isinstance(info["status"], str) and isinstance(info["iterations"], int)
    assert info["solve_time_s"] > 0.0 and np.isfinite(info["objective"])

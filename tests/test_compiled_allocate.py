"""``qp_wbc``'s allocate in one compiled call (:mod:`wbc.wholebody.compiled_allocate`)
gives the layered calls' numbers.

Tick by tick on replays (the same states through a fused and a layered allocator: the
efforts, the applied force, the path, the objects a user reads afterwards; standing,
swaying, with the trunk's L1 loop, trotting with the force MPC), over whole closed-loop
runs, on a tick whose QP fails and on non-finite input (the same fallback), and it is
taken only where it applies.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from scenarios import build, models
from scenarios.build import load_scenario
from scenarios.replay import Replay, replay
from scenarios.runner import simulate
from wbc.wholebody import native
from wbc.wholebody.allocator import WholeBodyAllocator

REQUIRED = os.environ.get("L1WBC_REQUIRE_COMPILED") == "1"
pytestmark = pytest.mark.skipif(native.extension() is None and not REQUIRED,
                                reason=f"no compiled tick: {native.active_path()}")


def _close(mine: np.ndarray, reference: np.ndarray, scale: float = 1e-9) -> None:
    np.testing.assert_allclose(mine, reference, rtol=0,
                               atol=scale * (1 + np.abs(reference).max(initial=0)))


def _again(run: Replay, s) -> Replay:
    """A second fresh controller + allocator pair for the states of ``run``."""
    robot = models.controller_robot(s)
    allocator = build.allocator(s, controller="l1pd")
    allocator.reset(robot)
    controller = build.task_controller("l1pd", s)
    controller.reset(run.log.X[0])
    return Replay(run.log, robot, controller, allocator, run.reference)


def _twin_ticks(name: str, ticks: int, overrides: tuple[str, ...] = ()):
    """(fused result, layered result, fused allocator, layered allocator) per replayed
    tick: the run's states through two fresh controller + allocator pairs."""
    s = load_scenario(name, [f"duration={ticks / 1000 + 0.05}", *overrides])
    fused = replay(s)
    layered = _again(fused, s)
    layered.allocator.fused = False
    for (_, _, mine), (_, _, theirs) in zip(fused.ticks(0, ticks), layered.ticks(0, ticks),
                                            strict=True):
        yield mine, theirs, fused.allocator, layered.allocator


@pytest.mark.parametrize(("name", "ticks", "overrides"), [
    ("b1z1-reach", 1300, ()), ("z1-rail-reach", 300, ()), ("anymal-kinova-reach", 300, ()),
    ("b1z1-reach", 1300, ("controller.wbc.max_normal_force=170",)),
    ("b1z1-sway", 300, ()), ("b1z1-stand-carry", 300, ()), ("b1z1-walk-carry", 700, ()),
    ("b1z1-walk-carry", 700, ("gait.duty_factor=0.6", "gait.force_ramp=0.025"))])
def test_each_tick_equals_the_layered_calls(name: str, ticks: int,
                                            overrides: tuple[str, ...]) -> None:
    """Efforts, applied force, path, status, objective and the contact forces to 1e-9,
    every tick but the first taking the compiled step; and what a user reads after a tick
    (the tick's arrays, the references, the plan's trunk rows, the task targets) is the
    layered path's."""
    paths = set()
    for mine, theirs, alloc, other in _twin_ticks(name, ticks, overrides):
        _close(mine.tau, theirs.tau)
        _close(mine.applied_force, theirs.applied_force)
        assert mine.saturated == theirs.saturated
        for key in ("path", "status", "fallback", "iterations"):
            assert mine.info[key] == theirs.info[key], key
        assert mine.info["objective"] == pytest.approx(theirs.info["objective"], rel=1e-9,
                                                       abs=1e-9)
        if "contact_forces" in theirs.info:
            _close(mine.info["contact_forces"], theirs.info["contact_forces"])
        paths.add(theirs.info["path"])
        for task in ("tool_task", "posture_task", "effort_task"):
            _close(getattr(alloc, task).target, getattr(other, task).target)
        for contact, twin in zip(alloc.contacts, other.contacts, strict=True):
            _close(contact.target, twin.target)
    assert alloc._one_call is not None and alloc._one_call.ticks == ticks - 1
    assert other._one_call is None
    mine_arrays, their_arrays = alloc.tick_arrays, other.tick_arrays
    for field in ("mass_matrix", "nonlinear_effects", "posture_acceleration", "joint_lower",
                  "joint_upper", "contact_jacobian", "tool_force"):
        _close(getattr(mine_arrays, field), getattr(their_arrays, field))
    for mine, theirs in zip(alloc.references, other.references, strict=True):
        _close(mine, theirs)
    if other.plan is not None:
        _close(alloc.plan.trunk_acceleration, other.plan.trunk_acceleration)
        np.testing.assert_array_equal(alloc.plan.stance, other.plan.stance)
    np.testing.assert_array_equal(mine_arrays.stance, their_arrays.stance)
    for field in ("swing_target", "force_plan", "force_upper"):
        # (two fresh layered allocators' MPC plans on the same states differ in their
        # last bits too: 1.5e-11 N after 700 ticks of this run)
        mine, theirs = getattr(mine_arrays, field), getattr(their_arrays, field)
        assert (mine is None) == (theirs is None), field
        if theirs is not None:
            np.testing.assert_array_equal(np.isnan(mine), np.isnan(theirs))
            _close(np.nan_to_num(mine), np.nan_to_num(theirs))
    if overrides or name == "b1z1-walk-carry":  # the other paths were compared too
        assert paths - {"reference"}, paths


@pytest.mark.parametrize(("name", "duration"), [("b1z1-reach", 1.5), ("z1-rail-reach", 0.5),
                                                ("anymal-kinova-reach", 0.5),
                                                ("b1z1-walk-carry", 0.8)])
def test_a_fused_run_equals_a_layered_run(monkeypatch, name: str, duration: float) -> None:
    """Whole closed-loop runs: the same efforts and tool states tick by tick (1e-9)."""
    s = load_scenario(name, [f"duration={duration}"])
    fused = simulate(s, "l1pd")
    monkeypatch.setattr(WholeBodyAllocator, "fused", False)
    layered = simulate(s, "l1pd")
    assert fused.status == layered.status == "ok"
    _close(fused.tau, layered.tau)
    _close(fused.X, layered.X)


def test_a_failed_solve_falls_back_as_the_layered_path_does(monkeypatch) -> None:
    """A tick whose solve the allocator rejects (here: a feasibility tolerance no solution
    meets, on a tick whose limits bind) gets the layered fallback: the reason, the clipped
    reference efforts, the failure count."""
    results = {}
    for fused in (True, False):
        run = replay(load_scenario("b1z1-reach", ["duration=1.3",
                                                  "controller.wbc.max_normal_force=170"]))
        alloc = run.allocator
        alloc.fused = fused
        out = []
        for k, _, result in run.ticks(0, 1250):
            if k == 1000:
                alloc.feasibility_tol = -1.0  # every QP solution now counts as violating
            out.append(result)
        results[fused] = (out, alloc.failures)
    (mine, mine_failures), (theirs, their_failures) = results[True], results[False]
    assert mine_failures == their_failures > 0
    for a, b in zip(mine, theirs, strict=True):
        assert a.info["status"] == b.info["status"] and a.info["fallback"] == b.info["fallback"]
        _close(a.tau, b.tau)


def test_non_finite_input_falls_back_as_the_layered_path_does() -> None:
    """A NaN in the commanded force: the layered path's fallback (the previous tick's
    reference efforts), and the next finite tick takes the compiled step again."""
    run = replay(load_scenario("b1z1-reach", ["duration=0.1"]))
    alloc = run.allocator
    ticks = run.ticks(0, 40)
    for _ in range(30):
        next(ticks)
    _, _, result = next(ticks)
    expected = np.clip(alloc.references[1], -alloc.limit, alloc.limit)
    kin = run.robot.kinematics(run.log.q[31], run.log.v[31], run.log.t[31])
    bad = alloc.allocate(np.array([np.nan, 0.0, 0.0]), kin)
    assert bad.info["fallback"] and bad.info["status"] == "non-finite input"
    _close(bad.tau, expected)
    before = alloc._one_call.ticks
    kin = run.robot.kinematics(run.log.q[32], run.log.v[32], run.log.t[32])
    good = alloc.allocate(result.applied_force, kin)
    assert not good.info["fallback"] and alloc._one_call.ticks == before + 1


TALOS = str(Path(__file__).parent / "data" / "talos-stand.toml")


@pytest.mark.parametrize(("name", "overrides"), [
    ("b1z1-slope", ()), (TALOS, ())])
def test_it_is_taken_only_where_it_applies(name: str, overrides: tuple[str, ...]) -> None:
    """Shaped ground (contacts in the ground's frames), soles: the layered path."""
    run = replay(load_scenario(name, ["duration=0.06", *overrides]))
    for _ in run.ticks(0, 20):
        pass
    assert run.allocator._one_call is None

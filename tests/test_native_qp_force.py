"""The compiled ``qp_force`` (``_l1wbc_tick.RealizedForce``) gives the Python tick's numbers.

Tick by tick on replayed states of the paper's robot (no limit: every tick takes the exact
shortcut; limits binding: ProxSuite on the ticks where one binds) and of a redundant arm
(the null-space posture's map and efforts handed in), and over whole closed-loop runs, the
two paths agree to 1e-9 and take the same path on every tick; both give the paper's J^T F
where no limit binds; failures fall back as the Python path does. Where the extension is
not built these tests skip, except under ``L1WBC_REQUIRE_COMPILED=1`` (CI), which fails.
"""

from __future__ import annotations

import collections
import logging
import os

import numpy as np
import pytest

from robots.extension import active_path, extension
from scenarios import models
from scenarios.build import load_scenario
from scenarios.runner import simulate
from tests.test_null_space import SCENARIO as PANDA
from wbc.qp.fixed_base import QPForceAllocator
from wbc.qp.realized_force import CompiledRealizedForce
from wbc.qp.solvers import ProxsuiteSolver

REQUIRED = os.environ.get("L1WBC_REQUIRE_COMPILED") == "1"
pytestmark = pytest.mark.skipif(extension() is None and not REQUIRED,
                                reason=f"no compiled tick: {active_path()}")


def _twins(limit=None):
    """A compiled and a Python ``qp_force`` for the paper's robot (limits ``limit``)."""
    s = load_scenario("paper-fig4")
    robot = models.controller_robot(s)
    compiled, python = QPForceAllocator(limit), QPForceAllocator(limit)
    python.compiled = False
    compiled.reset(robot)
    python.reset(robot)
    assert compiled.native is not None and python.native is None, active_path()
    return s, robot, compiled, python


def _replay(robot, compiled, python, states, forces):
    """Both allocators on the same ticks: the largest |tau| and |applied| differences and
    each path's tick counts."""
    worst_tau = worst_applied = 0.0
    paths: collections.Counter = collections.Counter()
    for (q, v), force in zip(states, forces, strict=True):
        a = compiled.allocate(force, robot.kinematics(q, v))
        b = python.allocate(force, robot.kinematics(q, v))
        assert a.info["path"] == b.info["path"] and a.saturated == b.saturated
        assert a.info["fallback"] == b.info["fallback"] is False
        assert (a.info["status"], a.info["iterations"]) == (b.info["status"],
                                                             b.info["iterations"])
        assert a.info["objective"] == pytest.approx(b.info["objective"], rel=1e-9,
                                                    abs=1e-9)
        worst_tau = max(worst_tau, float(np.max(np.abs(a.tau - b.tau))))
        worst_applied = max(worst_applied, float(np.max(np.abs(a.applied_force
                                                               - b.applied_force))))
        paths[a.info["path"]] += 1
    return worst_tau, worst_applied, paths


def _count_compiled_calls(monkeypatch) -> dict[str, int]:
    """Count the compiled tick's calls (so a whole-run comparison is not two Python runs)."""
    calls = {"n": 0}
    solve = CompiledRealizedForce.solve

    def counted(self, *args):
        calls["n"] += 1
        return solve(self, *args)

    monkeypatch.setattr(CompiledRealizedForce, "solve", counted)
    return calls


def _paper_states(limit, seed: int):
    """The twin allocators (``limit``: their effort limits, None: the paper's), and the
    states of every fifth tick of a 1.5 s paper-fig4 run with random task forces [N]."""
    _, robot, compiled, python = _twins(limit)
    log = simulate(load_scenario("paper-fig4", ["duration=1.5"]), "l1pd")
    states = list(zip(log.q[::5], log.v[::5], strict=True))
    rng = np.random.default_rng(seed)
    forces = [rng.normal(0.0, 40.0, 2) for _ in states]
    return robot, compiled, python, states, forces


def test_each_tick_equals_the_python_tick_and_is_the_papers_jt() -> None:
    """No limit (the paper's robot): every tick's optimum is J^T F, proved by the shortcut
    on both paths, without ProxSuite."""
    robot, compiled, python, states, forces = _paper_states(None, seed=3)
    worst_tau, worst_applied, paths = _replay(robot, compiled, python, states, forces)
    assert worst_tau <= 1e-9 and worst_applied <= 1e-9, (worst_tau, worst_applied)
    assert paths == {"equality": len(states)}
    for (q, v), force in zip(states[:50], forces[:50], strict=True):
        kin = robot.kinematics(q, v)
        result = compiled.allocate(force, kin)
        np.testing.assert_allclose(result.tau, force.dot(kin.task.jacobian), rtol=0, atol=1e-9)
        np.testing.assert_allclose(result.applied_force, force, rtol=0, atol=1e-9)


def test_ticks_with_binding_limits_equal_the_python_ticks() -> None:
    """Limits that bind on part of the ticks: ProxSuite on those (same settings and warm
    start on both paths), the shortcut on the others, the same efforts to 1e-9."""
    robot, compiled, python, states, forces = _paper_states(np.array([30.0, 32.0]), seed=4)
    worst_tau, worst_applied, paths = _replay(robot, compiled, python, states, forces)
    assert worst_tau <= 1e-9 and worst_applied <= 1e-9, (worst_tau, worst_applied)
    assert paths["qp"] > 50 and paths["equality"] > 50, paths
    assert compiled.native.initializations == python.solver.initializations == 1


def test_a_redundant_arm_run_equals_the_python_run(monkeypatch, tmp_path) -> None:
    """The Panda (7 joints, 3 axes): the posture's map and efforts come from Python, the QP
    is solved compiled; a whole run gives the Python run's efforts to 1e-9."""
    path = tmp_path / "panda-reach.toml"
    path.write_text(PANDA)
    s = load_scenario(str(path), ["duration=1.5"])
    calls = _count_compiled_calls(monkeypatch)
    compiled = simulate(s, "l1pd@qp_force")
    assert calls["n"] == 1500
    monkeypatch.setattr(QPForceAllocator, "compiled", False)
    python = simulate(s, "l1pd@qp_force")
    assert compiled.status == python.status == "ok"
    np.testing.assert_allclose(compiled.tau, python.tau, rtol=0, atol=1e-9)


@pytest.mark.parametrize("scenario", ["paper-fig4", "paper-limits"])
def test_a_compiled_run_equals_a_python_run(monkeypatch, scenario: str) -> None:
    """Whole closed-loop runs of ``l1pd@qp_force``: the same efforts and states to 1e-9,
    the compiled tick taken on one and not on the other."""
    assert extension() is not None, active_path()  # (not two Python runs)
    s = load_scenario(scenario, ["duration=2.0"])
    calls = _count_compiled_calls(monkeypatch)
    compiled = simulate(s, "l1pd@qp_force")
    assert calls["n"] == 2000  # every tick of the first run went through the compiled call
    monkeypatch.setattr(QPForceAllocator, "compiled", False)
    python = simulate(s, "l1pd@qp_force")
    assert compiled.status == python.status == "ok"
    np.testing.assert_allclose(compiled.tau, python.tau, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.X, python.X, rtol=0, atol=1e-9)


def test_failures_fall_back_as_the_python_path_does() -> None:
    """A non-finite command and a backend that stops early (max_iter = 1 with a limit
    binding) give the Python path's safe command, status and count."""
    s, robot, compiled, python = _twins(np.array([30.0, 32.0]))
    log = simulate(load_scenario("paper-fig4", ["duration=0.01"]), "l1pd")
    kin_args = (log.q[0], log.v[0])
    for alloc in (compiled, python):
        result = alloc.allocate(np.array([np.nan, 1.0]), robot.kinematics(*kin_args))
        assert result.info["fallback"] and result.info["status"] == "non-finite input"
        assert result.info["path"] == "none" and alloc.last_solution is None
        assert np.isfinite(result.tau).all() and alloc.failures == 1
    strict = [ProxsuiteSolver(max_iter=1), ProxsuiteSolver(max_iter=1)]
    outcomes = []
    for alloc, solver in zip((compiled, python), strict, strict=True):
        alloc.solver = solver
        alloc.reset(robot)
        outcomes.append(alloc.allocate(np.array([300.0, -400.0]), robot.kinematics(*kin_args)))
    a, b = outcomes
    assert a.info["fallback"] and b.info["fallback"]
    assert a.info["status"] == b.info["status"] == "PROXQP_MAX_ITER_REACHED"
    np.testing.assert_array_equal(a.tau, b.tau)
    assert compiled.native is not None  # (the compiled tick ran with the new backend)


def test_a_subclass_runs_the_python_path_and_says_so(caplog) -> None:
    """A user's subclass may change the problem: it runs the Python tick, logged once."""
    class Weighted(QPForceAllocator):
        pass

    robot = models.controller_robot(load_scenario("paper-fig4"))
    alloc = Weighted()
    with caplog.at_level(logging.INFO, logger="wbc.qp.fixed_base"):
        alloc.reset(robot)
    assert alloc.native is None
    assert "Weighted is a subclass of qp_force: its ticks run the Python path" in caplog.text


def test_a_nan_state_on_a_redundant_arm_falls_back(tmp_path) -> None:
    """The Panda's posture terms need M and J at the state: a NaN state takes the Python
    tick's safe command (not an exception out of ``allocate``)."""
    path = tmp_path / "panda-reach.toml"
    path.write_text(PANDA)
    robot = models.controller_robot(load_scenario(str(path)))
    alloc = QPForceAllocator()
    alloc.reset(robot)
    assert alloc.native is not None and alloc.posture.active
    kin = robot.kinematics(np.full(robot.model.nq, np.nan), np.zeros(robot.model.nv))
    result = alloc.allocate(np.array([1.0, 2.0, 3.0]), kin)
    assert result.info["fallback"] and result.info["status"] == "non-finite input"

"""The seam of the whole-body tick (wbc.wholebody.tick): the QP assembled from the tick's
arrays is the formulation's QP, the pure function of the arrays gives the allocator's
solution, and a run solved from the arrays gives the efforts of a run assembled from the
formulation's terms."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from scenarios import build, models
from scenarios.build import load_scenario
from scenarios.replay import replay
from scenarios.runner import simulate
from wbc.qp.problem import DenseQP
from wbc.qp.solvers import ProxsuiteSolver
from wbc.wholebody.allocator import WholeBodyAllocator
from wbc.wholebody.tick import TickWorkspace, assemble, solve_tick

QP_FIELDS = ("H", "g", "A", "b", "C", "l", "u", "lb", "ub")


def _replay(name: str, ticks: int, every: int):
    """Yield (allocator, path) after each ``every``-th tick of an l1pd replay of ``name``."""
    run = replay(load_scenario(name, [f"duration={ticks / 1000 + 0.05}"]))
    for k, _, result in run.ticks(0, ticks):
        if k % every == 0:
            yield run.allocator, result.info["path"]


@pytest.mark.parametrize(("name", "ticks", "every"), [
    ("b1z1-reach", 400, 40),        # standing on four feet, arm reaching
    ("b1z1-walk-carry", 700, 10),   # trotting: swing feet, planned forces
    ("z1-rail-reach", 300, 50),     # fixed base: no contacts, no unactuated rows
])
def test_the_arrays_assemble_the_formulations_qp(name: str, ticks: int, every: int) -> None:
    """Every matrix and vector of the QP written from the arrays equals the one the
    formulation stacks from its terms, to rounding (1e-12 of each array's scale)."""
    stances = set()
    for alloc, _ in _replay(name, ticks, every):
        formulation = alloc.formulation_qp()
        workspace = alloc.tick_solver.workspace
        lean = assemble(workspace.structure, alloc.tick_arrays, alloc._tool, alloc._reference,
                        DenseQP.zeros(formulation.n, formulation.n_eq, formulation.n_in))
        for field in QP_FIELDS:
            want, got = getattr(formulation, field), getattr(lean, field)
            assert got.shape == want.shape, field
            np.testing.assert_array_equal(np.isinf(got), np.isinf(want), err_msg=field)
            finite = np.isfinite(want)
            scale = 1.0 + (np.abs(want[finite]).max() if finite.any() else 0.0)
            np.testing.assert_allclose(got[finite], want[finite], rtol=0, atol=1e-12 * scale,
                                       err_msg=field)
        assert lean.constant == pytest.approx(formulation.constant, rel=1e-12, abs=1e-12)
        stances.add(tuple(alloc.tick_arrays.stance))
    if name == "b1z1-walk-carry":  # a swing pair and all four feet down were compared
        assert (True,) * 4 in stances and any(not all(stance) for stance in stances)


def test_solve_tick_is_a_function_of_the_arrays() -> None:
    """A fresh workspace and the recorded arrays alone give the allocator's solution: on a
    standing tick (the reference) and on walking ticks of every path, to 1e-9."""
    paths = collections.Counter()
    for name, ticks, every in (("b1z1-reach", 200, 50), ("b1z1-walk-carry", 600, 7)):
        for alloc, path in _replay(name, ticks, every):
            workspace = TickWorkspace(alloc.tick_solver.workspace.structure,
                                      ProxsuiteSolver(initial_guess="equality"))
            solution = solve_tick(alloc.tick_arrays, workspace)
            assert solution.path == path
            x = alloc.last_solution.x
            scale = 1.0 + np.abs(x).max()
            tol = 1e-9 if path != "qp" else 1e-6  # a cold ProxSuite start vs a warm one
            np.testing.assert_allclose(solution.result.x, x, rtol=0, atol=tol * scale)
            np.testing.assert_allclose(solution.tau, alloc.efforts(x), rtol=0,
                                       atol=tol * (1 + np.abs(solution.tau).max()))
            paths[path] += 1
    assert paths["reference"] and paths["equality"] and paths["qp"]


@pytest.mark.parametrize(("name", "duration"), [("b1z1-reach", 0.6), ("b1z1-walk-carry", 0.8),
                                                ("z1-rail-reach", 0.4)])
def test_a_run_from_the_arrays_equals_a_run_from_the_terms(monkeypatch, name: str,
                                                           duration: float) -> None:
    """The same efforts, tick by tick (1e-9 N m), whether each tick is solved from its
    arrays (the default) or assembled from the formulation's terms."""
    s = load_scenario(name, [f"duration={duration}"])
    lean = simulate(s, "l1pd")
    monkeypatch.setattr(WholeBodyAllocator, "lean", False)
    terms = simulate(s, "l1pd")
    assert lean.status == terms.status == "ok"
    np.testing.assert_allclose(lean.tau, terms.tau, rtol=0, atol=1e-9)


def test_a_reweighted_task_reaches_the_arrays() -> None:
    """set_weight on the formulation (per-row weights included) rebuilds the structure the
    arrays are read against: the lean QP still equals the formulation's."""
    s = load_scenario("b1z1-reach", ["duration=0.1"])
    robot = models.controller_robot(s)
    alloc = build.allocator(s, controller="l1pd")
    alloc.reset(robot)
    kin = robot.kinematics(models.initial_configuration(s), np.zeros(robot.model.nv), 0.0)
    alloc.allocate(np.zeros(robot.task_dim), kin)
    alloc._form.set_weight("posture", np.linspace(1e-3, 1e-1, len(robot.actuated)))
    alloc._form.set_weight("trunk", 5.0)
    alloc.allocate(np.array([3.0, -2.0, 1.0])[:robot.task_dim], kin)
    structure = alloc.tick_solver.workspace.structure
    assert structure.trunk_weight.tolist() == [5.0] * 6
    formulation = alloc.formulation_qp()
    lean = assemble(structure, alloc.tick_arrays, alloc._tool, alloc._reference,
                    DenseQP.zeros(formulation.n, formulation.n_eq, formulation.n_in))
    np.testing.assert_allclose(lean.H, formulation.H, rtol=0,
                               atol=1e-12 * np.abs(formulation.H).max())
    np.testing.assert_allclose(lean.g, formulation.g, rtol=0,
                               atol=1e-12 * (1 + np.abs(formulation.g).max()))

"""The compiled tick (``_l1wbc_tick``) gives the numbers of the Python reference.

Tick by tick on replays of the built-in B1 + Z1 and Z1 rail scenarios (every path:
reference, equality, ProxQP), and over whole runs, the two paths agree to 1e-9; the
compiled path resets its warm start with the backend's, refuses arrays of the wrong shape
by name, and gives way to the Python path for a user's task. Where the extension is not
built these tests skip, except under ``L1WBC_REQUIRE_COMPILED=1`` (CI), which fails.
"""

from __future__ import annotations

import collections
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from examples.level_tool import LevelToolTask
from scenarios.build import load_scenario
from scenarios.replay import replay
from scenarios.runner import simulate
from wbc.qp.solvers import ProxsuiteSolver
from wbc.wholebody import native
from wbc.wholebody.allocator import WholeBodyAllocator
from wbc.wholebody.native import CompiledTick
from wbc.wholebody.tick import TickWorkspace, solve_tick

REQUIRED = os.environ.get("L1WBC_REQUIRE_COMPILED") == "1"


def test_the_compiled_tick_is_built_where_required() -> None:
    """CI builds the extension from a clean clone; a missing one fails there."""
    if not REQUIRED:
        pytest.skip("L1WBC_REQUIRE_COMPILED is not set")
    assert native.extension() is not None, native.active_path()


pytestmark = pytest.mark.skipif(native.extension() is None and not REQUIRED,
                                reason=f"no compiled tick: {native.active_path()}")


RAMPED = ("gait.duty_factor=0.6", "gait.force_ramp=0.025")
"""A trot whose feet ramp their forces in and out (per-tick force caps)."""
SLOPED = ("terrain.start=0.45", "terrain.blend=0.3", "gait.speed=0.4")
"""b1z1-slope's ground brought within a short run's reach."""


def _twin_solutions(name: str, ticks: int, overrides: tuple[str, ...] = ()):
    """(python, compiled) solutions of each replayed tick, each path with its own
    warm-started backend fed the same sequence."""
    run = replay(load_scenario(name, [f"duration={ticks / 1000 + 0.05}", *overrides]))
    python = compiled = None
    for _, _, _ in run.ticks(0, ticks):
        alloc = run.allocator
        if python is None:
            structure = alloc.tick_solver.workspace.structure
            python = TickWorkspace(structure, ProxsuiteSolver(initial_guess="equality"))
            compiled = CompiledTick(structure, ProxsuiteSolver(initial_guess="equality"))
        yield (solve_tick(alloc.tick_arrays, python), compiled.solve(alloc.tick_arrays),
               alloc.tick_arrays)


TALOS = str(Path(__file__).parent / "data" / "talos-stand.toml")
"""Talos on its soles (``robot.sole``): each sole's 6 motion rows apart from its 12
corner forces."""


@pytest.mark.parametrize(("name", "ticks", "overrides"), [
    ("b1z1-reach", 150, ()), ("b1z1-walk-carry", 700, ()), ("z1-rail-reach", 150, ()),
    ("b1z1-walk-carry", 700, RAMPED), ("b1z1-slope", 1300, SLOPED), (TALOS, 300, ())])
def test_each_tick_equals_the_python_reference(name: str, ticks: int,
                                               overrides: tuple[str, ...]) -> None:
    """Same path, and x, tau, a_des, the references and the applied force to 1e-9 (scaled
    by 1 + max |.|); the applied force is the paper mapping's F of x. Also with force
    caps (a ramped trot) and with contacts in a slope's frames."""
    paths: collections.Counter = collections.Counter()
    for py, comp, arrays in _twin_solutions(name, ticks, overrides):
        assert comp.path == py.path
        assert comp.result.success == py.result.success and comp.result.status == py.result.status
        for mine, reference in ((comp.result.x, py.result.x), (comp.tau, py.tau),
                                (comp.tool.acceleration, py.tool.acceleration),
                                (comp.tool.inverse_lambda, py.tool.inverse_lambda),
                                (comp.reference.f_ref, py.reference.f_ref),
                                (comp.reference.tau_ref, py.reference.tau_ref),
                                (comp.reference.dynamics, py.reference.dynamics),
                                (comp.applied_force, py.applied_force)):
            np.testing.assert_allclose(mine, reference, rtol=0,
                                       atol=1e-9 * (1 + np.abs(reference).max(initial=0)))
        assert comp.result.objective == pytest.approx(py.result.objective, rel=1e-9, abs=1e-9)
        # the applied force's paper mapping gives the solution's tool acceleration
        a, tool = py.result.x[:arrays.mass_matrix.shape[0]], py.tool
        np.testing.assert_allclose(tool.inverse_lambda @ py.applied_force,
                                   arrays.tool_jacobian @ a + tool.drift, atol=1e-9)
        paths[py.path] += 1
    if name == "b1z1-walk-carry" and not overrides:  # every path was compared
        assert paths["reference"] and paths["equality"] and paths["qp"], paths
    if overrides == RAMPED:  # the caps were there and bound
        assert arrays.force_upper is not None and paths["qp"], paths


@pytest.mark.parametrize(("name", "duration", "atol"), [
    ("b1z1-reach", 0.5, 1e-9), ("b1z1-walk-carry", 0.7, 1e-9), ("z1-rail-reach", 0.3, 1e-9),
    (TALOS, 0.4, 1e-6)])
def test_a_compiled_run_equals_a_python_run(monkeypatch, name: str, duration: float,
                                            atol: float) -> None:
    """Whole closed-loop runs: the same efforts tick by tick (1e-9 N m), the compiled path
    taken on every tick of one and on none of the other. Talos' first 10 ticks are
    ProxSuite solves (11-42 iterations, to the run's 1e-6) on which the wheel's build and
    the header-only C++ differ by 1e-8 N m, and the loop carries that on (each tick given
    the same arrays agrees to 1e-9: the test above): 1e-6 N m there."""
    assert native.extension() is not None, native.active_path()  # (not two Python runs)
    s = load_scenario(name, [f"duration={duration}"])
    compiled = simulate(s, "l1pd")
    monkeypatch.setattr(WholeBodyAllocator, "compiled", False)
    python = simulate(s, "l1pd")
    assert compiled.status == python.status == "ok"
    np.testing.assert_allclose(compiled.tau, python.tau, rtol=0, atol=atol)
    np.testing.assert_allclose(compiled.X, python.X, rtol=0, atol=atol)


def test_a_backend_reset_resets_the_compiled_warm_start() -> None:
    """The allocator resets its backend when it rejects a solution; the compiled ProxQP
    then starts with init again (a second initialization), not from the rejected x."""
    run = replay(load_scenario("b1z1-walk-carry", ["duration=0.8"]))
    alloc = run.allocator
    inits = []
    for k, _, _ in run.ticks(0, 750):
        if k == 400:
            alloc.solver.reset()
        inits.append(alloc.tick_solver.compiled.initializations)
    assert inits[399] == 1 and inits[-1] == 2, (inits[399], inits[-1])


def test_arrays_of_the_wrong_shape_are_refused_by_name() -> None:
    run = replay(load_scenario("b1z1-reach", ["duration=0.06"]))
    next(run.ticks(0, 1))
    alloc = run.allocator
    arrays = alloc.tick_arrays
    arrays.posture_acceleration = arrays.posture_acceleration[:-1].copy()
    with pytest.raises(ValueError, match="posture_acceleration"):
        alloc.tick_solver.compiled.solve(arrays)


def test_a_user_task_runs_the_python_path(caplog) -> None:
    """With a task of the user's, the run is assembled from the formulation (the Python
    path), and the allocator says so once."""
    run = replay(load_scenario("b1z1-reach", ["duration=0.06"]))
    alloc = run.allocator
    alloc.add_task("level", LevelToolTask(), weight=1.0)
    with caplog.at_level("WARNING", logger="wbc.wholebody.allocator"):
        for _ in run.ticks(0, 20):
            pass
    assert not alloc.compiled_path and alloc.tick_solver.compiled is None
    said = [r.getMessage() for r in caplog.records if "Python path" in r.getMessage()]
    assert said == ["qp_wbc: your task 'level' run on the Python path (the compiled tick "
                    "carries the built-in tasks and contacts only)"]


def test_version_names_the_path(tmp_path) -> None:
    """``l1wbc --version`` names the active path, and ``L1WBC_TICK=python`` switches to
    the reference (from another directory, through the installed entry point)."""
    def version(**env) -> str:
        out = subprocess.run([str(Path(sys.executable).parent / "l1wbc"), "--version"],
                             capture_output=True, text=True, cwd=tmp_path, check=True,
                             env={**os.environ, **env})
        return out.stdout

    assert "whole-body tick: compiled (_l1wbc_tick: ProxSuite" in version()
    assert "whole-body tick: python (L1WBC_TICK=python)" in version(L1WBC_TICK="python")


def test_the_api_pages_example_names_the_path(tmp_path) -> None:
    """docs/python-api.md's "Which whole-body tick runs" block, as printed, from another
    directory: it prints the compiled path."""
    import re

    text = (Path(__file__).resolve().parent.parent / "docs" / "python-api.md").read_text()
    section = text[text.index("## Which whole-body tick runs"):]
    code = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    (tmp_path / "example.py").write_text(code)
    out = subprocess.run([sys.executable, "example.py"], capture_output=True, text=True,
                         cwd=tmp_path, check=True, timeout=120)
    assert out.stdout.startswith("compiled (_l1wbc_tick: ProxSuite "), out.stdout
    assert "Pinocchio pass" in out.stdout, out.stdout

"""Which implementation solves a run's ticks from their arrays, and its state.

``qp_wbc`` hands each tick's :class:`~wbc.wholebody.arrays.TickArrays` to a
:class:`TickSolver`: the compiled tick (:class:`~wbc.wholebody.native.CompiledTick`) where
it is active and the run has only the built-in tasks and contacts, else the numpy
reference (:func:`~wbc.wholebody.tick.solve_tick` on a
:class:`~wbc.wholebody.tick.TickWorkspace`). Both give the same
:class:`~wbc.wholebody.arrays.TickSolution` (``tests/test_native_tick.py``). The structure
and both workspaces are rebuilt when the formulation changes (its ``revision``).
"""

from __future__ import annotations

import logging

import numpy as np

from wbc.qp.problem import DenseQP
from wbc.qp.solvers import QPSolver
from wbc.wholebody.arrays import TickArrays, TickSolution, TickStructure
from wbc.wholebody.native import CompiledTick, supports
from wbc.wholebody.tick import TickWorkspace, solve_tick

logger = logging.getLogger("wbc.wholebody.allocator")


class TickSolver:
    """A run's tick structure, the Python workspace and, where active, the compiled twin.

    The allocator's QP backend is given to :meth:`update`: its settings are used and its
    resets reset the compiled warm start too.
    """

    def __init__(self) -> None:
        self.structure: TickStructure | None = None
        self.workspace: TickWorkspace | None = None
        self.compiled: CompiledTick | None = None
        """The compiled tick of this structure, or None (the Python path)."""
        self._revision: int | None = None
        self._said_python = False

    def forget(self) -> None:
        """Drop the structure (a new run's formulation): the next :meth:`update` rebuilds."""
        self.structure = self.workspace = self.compiled = None
        self._revision = None

    def update(self, form, solver: QPSolver, effort_limit: np.ndarray,
               projection_inverse_weight: np.ndarray, swing_task: str | None,
               use_compiled: bool, python_only: list[str]) -> TickStructure:
        """The structure of ``form`` (rebuilt after any change of it), with the compiled
        tick when ``use_compiled`` and nothing in ``python_only`` (the user's terms, by
        name) keeps the run on the Python path; that is said once, as a warning."""
        if self.structure is not None and self._revision == form.revision:
            return self.structure
        self.structure = structure = TickStructure.of_formulation(
            form, effort_limit, projection_inverse_weight, swing_task)
        self.workspace = TickWorkspace(structure, solver)
        usable = use_compiled and supports(solver)
        self.compiled = CompiledTick(structure, solver) if usable and not python_only else None
        if usable and python_only and not self._said_python:
            self._said_python = True
            logger.warning("qp_wbc: your %s run on the Python path (the compiled tick carries "
                           "the built-in tasks and contacts only)", ", ".join(python_only))
        self._revision = form.revision
        return structure

    def solve(self, arrays: TickArrays, shortcuts: bool) -> tuple[TickSolution, DenseQP]:
        """The tick's solution from its arrays, and the QP buffers it wrote (read them only
        when the solution's path is ``"qp"``)."""
        if self.compiled is not None:
            return self.compiled.solve(arrays, shortcuts), self.compiled.qp
        assert self.workspace is not None
        return solve_tick(arrays, self.workspace, shortcuts), self.workspace.qp

"""The compiled tick behind the seam, and which path a run takes.

:mod:`wbc.wholebody.tick` is the reference: numpy functions from one tick's arrays
(:class:`~wbc.wholebody.arrays.TickArrays`) to its solution. The extension ``_l1wbc_tick``
(C++: Eigen and ProxSuite's header-only C++ API, bound with nanobind; sources in
``wbc/wholebody/native/``) computes the same three steps in one call: the tool's
acceleration, the consistent reference, then x_ref when the arrays prove it optimal, else
the QP written out for this problem, solved by the equality-constrained KKT solve or by
ProxQP with the settings of the Python backend. :class:`CompiledTick` is the twin of
:class:`~wbc.wholebody.tick.TickWorkspace` + :func:`~wbc.wholebody.tick.solve_tick`: the
same :class:`~wbc.wholebody.arrays.TickSolution`, tested equal tick by tick and over whole
runs (``tests/test_native_tick.py``).

Which path is active, and why, is :mod:`robots.extension`'s (re-exported here):
:func:`active_path`, :func:`extension`, ``L1WBC_TICK``.
"""

from __future__ import annotations

import numpy as np

from robots.extension import PATH_VARIABLE, active_path, extension
from wbc.qp.problem import DenseQP
from wbc.qp.shortcuts import PATHS
from wbc.qp.solvers import INFEASIBILITY_TOLERANCE, ProxsuiteSolver, SolveResult
from wbc.wholebody.arrays import Reference, TickArrays, TickSolution, TickStructure, ToolMapping
from wbc.wholebody.tick import applied_force

__all__ = ["PATH_VARIABLE", "CompiledTick", "active_path", "extension", "solution_of",
           "supports"]


def supports(solver: object) -> bool:
    """Whether the compiled tick can stand in for ``solver``'s solves: the extension is
    active and the backend is ProxSuite (the one it carries)."""
    return extension() is not None and isinstance(solver, ProxsuiteSolver)


class CompiledTick:
    """The compiled twin of :class:`~wbc.wholebody.tick.TickWorkspace`: one structure's
    QP buffers and warm start, and :meth:`solve` for :func:`~wbc.wholebody.tick.solve_tick`.

    Args:
        structure: the run's :class:`~wbc.wholebody.arrays.TickStructure`.
        solver: the allocator's ProxSuite backend; its settings are used, and each of its
            resets (a new run, a solution the allocator rejected) resets the compiled
            warm start too.
    """

    def __init__(self, structure: TickStructure, solver: ProxsuiteSolver) -> None:
        module = extension()
        if module is None:
            raise RuntimeError(f"the compiled tick is not available: {active_path()}")
        s = self.structure = structure
        self.solver = solver
        qp = self.qp = DenseQP.zeros(s.n, s.n_eq, s.n_in)
        manipulator = np.arange(s.nv)[s.manipulator]
        f = np.ascontiguousarray
        self._tick = module.Tick(
            s.nv, s.na, manipulator.astype(np.int64), list(s.force_dims), list(s.motion_dims),
            [f(c, dtype=float) for c in s.cones], f(s.stance_lower), f(s.stance_upper),
            f(s.force_weight), f(s.tool_weight), f(s.trunk_weight), f(s.posture_weight),
            f(s.effort_weight), f(s.swing_weight), f(s.projection_inverse_weight),
            f(s.effort_limit), np.asarray(s.joint_bounds, dtype=np.int64), s.floating_base,
            solver.eps_abs, solver.eps_rel, solver.max_iter, solver.check_duality_gap,
            solver.warm_start, solver.initial_guess == "equality", INFEASIBILITY_TOLERANCE,
            qp.H, qp.g, qp.A, qp.b, qp.C, qp.l, qp.u, qp.lb, qp.ub)
        self._generation = solver.generation
        self._views: dict[int, list] = {}

    @property
    def initializations(self) -> int:
        """How many times the compiled ProxQP was (re)built."""
        return self._tick.initializations

    @property
    def cold_retries(self) -> int:
        """Failed warm starts retried from scratch."""
        return self._tick.cold_retries

    def solve(self, t: TickArrays, shortcuts: bool = True) -> TickSolution:
        """:func:`~wbc.wholebody.tick.solve_tick` of ``t``, compiled (without
        ``shortcuts`` every tick's QP goes to ProxQP)."""
        if self.solver.generation != self._generation:
            self._tick.reset()
            self._generation = self.solver.generation
        try:
            buffer, m, success, status, iterations, solve_time, assembly_time, objective, \
                path = self._tick.solve(
                    t.mass_matrix, t.nonlinear_effects, t.tool_force, t.tool_jacobian,
                    t.tool_bias, t.contact_jacobian, t.contact_bias, t.stance,
                    t.swing_target, t.posture_acceleration, t.force_plan, t.joint_lower,
                    t.joint_upper, shortcuts, t.force_upper, t.motion_jacobian, t.motion_bias)
        except RuntimeError as exc:  # a singular system: what numpy raises on the Python path
            raise np.linalg.LinAlgError(str(exc)) from None
        return solution_of(self, t, buffer, m, (success, status, iterations, solve_time,
                                                assembly_time, objective, path))

    def views(self, k: int, m: int) -> list:
        """:meth:`_layout` for a k-dimensional tool force and ``m`` projection rows, made
        once per m."""
        views = self._views.get(m)
        if views is None:
            views = self._views[m] = self._layout(k, m)
        return views

    def _layout(self, k: int, m: int) -> list:
        """Where each array sits in the buffer a tick returns (wbc/wholebody/native/
        module.cpp): the vectors (a slice each), then the matrices row by row ((slice,
        shape) each); m: the projection's rows."""
        s = self.structure
        nv, nf, n, na = s.nv, s.nf, s.n, s.na
        sizes = (k, k, nv, nf, na, n, m, m, n, na, k, k * k, m * nv, nv * n)
        shapes = (None,) * 11 + ((k, k), (m, nv), (nv, n))
        ends = np.cumsum(sizes).tolist()
        return [slice(end - size, end) if shape is None else (slice(end - size, end), shape)
                for size, end, shape in zip(sizes, ends, shapes, strict=True)]


def solution_of(compiled: CompiledTick, t: TickArrays, buffer: np.ndarray, m: int,
                scalars: tuple) -> TickSolution:
    """The :class:`~wbc.wholebody.arrays.TickSolution` in ``buffer`` (a compiled call's,
    the layout of :meth:`CompiledTick._layout` with ``m`` projection rows) for the arrays
    ``t``; ``scalars``: (success, status, iterations, solve time [s], assembly time [s],
    objective, path index)."""
    success, status, iterations, solve_time, assembly_time, objective, path = scalars
    views = compiled.views(t.tool_force.shape[0], m)
    (a_des, drift, a_ref, f_ref, tau_ref, x_ref, rhs, row_weights, x, tau, applied,
     inverse_lambda, rows, dynamics) = views
    b = buffer
    a_des, drift, a_ref, f_ref, tau_ref, x_ref, rhs, row_weights, x, tau, applied = (
        b[a_des], b[drift], b[a_ref], b[f_ref], b[tau_ref], b[x_ref], b[rhs],
        b[row_weights], b[x], b[tau], b[applied])
    inverse_lambda = b[inverse_lambda[0]].reshape(inverse_lambda[1])
    rows = b[rows[0]].reshape(rows[1])
    dynamics = b[dynamics[0]].reshape(dynamics[1])
    result = SolveResult(x, success, status, iterations, solve_time, objective)
    tool = ToolMapping(a_des, inverse_lambda, drift)
    if not np.isfinite(applied[0]):  # (not PD, or x not finite): as the Python path does
        applied = applied_force(tool, t, x)
    return TickSolution(result, PATHS[path], tau, tool,
                        Reference(a_ref, f_ref, tau_ref, x_ref, rows, rhs, row_weights,
                                  dynamics), assembly_time, applied)

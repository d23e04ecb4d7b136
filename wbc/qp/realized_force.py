"""The ``qp_force`` problem written directly: two least-squares terms and a box.

:class:`RealizedForceQP` is the formulation of :class:`~wbc.qp.fixed_base.QPForceAllocator`
on the effort vector tau (na)::

    min_tau  ||A tau - b||^2_W + r ||tau - tau_jt||^2      s.t.  -limit <= tau <= limit

    A = P S^T,  b = P J^T F,  tau_jt = S J^T F,  P = (J J^T)^-1 J  (TaskKinematics.force_map)

so, in the :class:`~wbc.qp.problem.DenseQP` convention (1/2 x^T H x + g^T x + constant),

    H = 2 (A^T W A + r I),   g = -2 (A^T W b + r tau_jt),   constant = b^T W b + r |tau_jt|^2.

It is the same problem as stacking :class:`~wbc.qp.terms.RealizedForceTask`,
:class:`~wbc.qp.terms.BlockTargetTask` and :class:`~wbc.qp.terms.EffortBound` in a
:class:`~wbc.qp.formulation.QPFormulation` (a test checks H, g and the constant against that
stack), written out because it runs every control tick: the generic stacking costs about
twenty small numpy calls more per tick than these formulas.

:class:`CompiledRealizedForce` is its compiled twin (``_l1wbc_tick.RealizedForce``, sources
in ``wbc/qp/native/``): the allocator's whole tick in one call, from J and F to the
clipped efforts and the force they realize, through the same checks, the same formulas,
the same exact shortcut and ProxQP with the Python backend's settings and warm start
(tested equal to the Python tick, ``tests/test_native_qp_force.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from robots.extension import extension
from wbc.qp.problem import DenseQP, TickContext, VariableLayout
from wbc.qp.solvers import INFEASIBILITY_TOLERANCE, ProxsuiteSolver


class RealizedForceQP:
    """H, g and the box of ``qp_force`` at each tick (see the module docstring).

    Args:
        selection: S (na, nv); generalized efforts are S^T tau.
        limit: |tau| limits (na,) [N or N m], inf where unlimited.
        regularization: r [1 / (N or N m)^2].
        force_weight: W, scalar or per task axis (k,) [1/N^2].
        task_dim: k.
        force_map: kin -> P (k, nv) replacing (J J^T)^-1 J, e.g. the dynamically consistent
            Lambda J M^-1 (:meth:`~wbc.null_space.NullSpacePosture.force_map`), which leaves a
            null-space posture's efforts out of the realized force; None for the static map
            (the two agree for a square J).
    """

    def __init__(self, selection: np.ndarray, limit: np.ndarray, regularization: float,
                 force_weight: float | np.ndarray, task_dim: int,
                 force_map: Callable[[Any], np.ndarray] | None = None) -> None:
        na, nv = selection.shape
        self.layout = VariableLayout((("tau", na),))
        self.selection = selection
        self._full_actuation = na == nv and np.array_equal(selection, np.eye(nv))
        self.regularization = float(regularization)
        self.force_map = force_map
        weight = np.broadcast_to(np.asarray(force_weight, float), (task_dim,)).copy()
        if (weight < 0).any() or not np.isfinite(weight).all():
            raise ValueError(f"force_weight must be finite and >= 0, got {force_weight!r}")
        self._weight2 = 2.0 * weight[:, None]  # 2 W: H and g carry the factor 2
        self._reg_hessian = 2.0 * self.regularization * np.eye(na)
        self.qp = DenseQP.zeros(na, 0, 0)
        self.qp.lb[:], self.qp.ub[:] = -limit, limit
        self._weighted = np.zeros((task_dim, na))  # 2 W A

    def efforts_for(self, ctx: TickContext) -> np.ndarray:
        """tau_jt = S J^T F [N, N m], the paper's efforts (the regularization target); J^T F
        is left in ``ctx.extras["generalized_jt"]`` for :meth:`build`."""
        generalized = ctx.extras["generalized_jt"] = ctx.force.dot(ctx.task.jacobian)
        return generalized if self._full_actuation else self.selection.dot(generalized)

    def build(self, ctx: TickContext) -> DenseQP:
        """Write H, g and the constant of this tick (the box is fixed)."""
        qp, task, r = self.qp, ctx.task, self.regularization
        p_map = self.force_map(ctx.kin) if self.force_map else task.force_map()
        a_mat = p_map if self._full_actuation else p_map.dot(self.selection.T)
        b_vec = p_map.dot(ctx.extras["generalized_jt"])  # P J^T F
        tau_jt = ctx.extras["tau_jt"]
        weighted = np.multiply(a_mat, self._weight2, out=self._weighted)  # 2 W A
        np.dot(a_mat.T, weighted, out=qp.H)
        qp.H += self._reg_hessian
        np.add(b_vec.dot(weighted), 2.0 * r * tau_jt, out=qp.g)
        np.negative(qp.g, out=qp.g)
        qp.constant = float(0.5 * b_vec.dot(self._weight2[:, 0] * b_vec)
                            + r * tau_jt.dot(tau_jt))
        return qp


class CompiledRealizedForce:
    """``qp_force``'s tick compiled (see the module docstring), for one run.

    Args:
        selection: S (na, nv). full_actuation: S = I.
        limit: |tau| limits (na,) [N or N m], inf where unlimited.
        saturation_level: |tau| at or above which an effort counts as saturated (na,).
        regularization, force_weight, task_dim: as :class:`RealizedForceQP`.
        feasibility_tol: largest accepted bound violation of a ProxQP solution.
        solver: the allocator's ProxSuite backend: its settings are used, and each of its
            resets (a new run, a rejected solution) resets the compiled warm start too.
    """

    def __init__(self, selection: np.ndarray, full_actuation: bool, limit: np.ndarray,
                 saturation_level: np.ndarray, regularization: float,
                 force_weight: float | np.ndarray, task_dim: int, feasibility_tol: float,
                 solver: ProxsuiteSolver) -> None:
        module = extension()
        if module is None:
            raise RuntimeError("the compiled qp_force needs the extension _l1wbc_tick")
        f = np.ascontiguousarray
        weight = np.broadcast_to(np.asarray(force_weight, float), (task_dim,))
        self.solver = solver
        self._generation = solver.generation
        self._force = module.RealizedForce(
            f(selection, dtype=float), full_actuation, f(limit, dtype=float),
            f(saturation_level, dtype=float), float(regularization), f(weight),
            float(feasibility_tol), solver.eps_abs, solver.eps_rel, solver.max_iter,
            solver.check_duality_gap, solver.warm_start, solver.initial_guess == "equality",
            INFEASIBILITY_TOLERANCE)
        na = selection.shape[0]
        self._slices = (slice(0, na), slice(na, 2 * na), slice(2 * na, 2 * na + task_dim))

    @property
    def initializations(self) -> int:
        """How many times the compiled ProxQP was (re)built."""
        return self._force.initializations

    def solve(self, jacobian: np.ndarray, force: np.ndarray, q: np.ndarray, v: np.ndarray,
              tau_null: np.ndarray | None, force_map: np.ndarray | None,
              shortcuts: bool) -> tuple:
        """One tick: (x, tau, applied, success, status, iterations, prepare_time_s,
        build_time_s, solve_time_s, objective, path index, saturated); the path index is
        one of :data:`~wbc.qp.shortcuts.PATHS`, or 3 for a tick that failed before any
        path was tried (the Python tick's ``"none"``). On failure (success False)
        ``status`` is the reason, tau and applied are NaN, and x is NaN unless ProxQP
        returned one (iterations >= 0)."""
        if self.solver.generation != self._generation:
            self._force.reset()
            self._generation = self.solver.generation
        buffer, *rest = self._force.solve(jacobian, force, q, v, tau_null, force_map,
                                          shortcuts)
        x, tau, applied = self._slices
        return (buffer[x], buffer[tau], buffer[applied], *rest)

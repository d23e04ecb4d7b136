"""QPFormulation: the terms of :mod:`wbc.qp.problem` stacked into one preallocated QP.

The formulation only stacks: tasks and limits linearize themselves at the tick's state
(:mod:`wbc.qp.terms`, :mod:`wbc.wholebody.contacts`), the solver (:mod:`wbc.qp.solvers`) solves.
With task i's rows (A_i, b_i) and diagonal weights W_i::

    H = 2 sum_i A_i^T W_i A_i,   g = -2 sum_i A_i^T W_i b_i,   constant = sum_i b_i^T W_i b_i

so that the QP's objective equals the summed task costs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from robots.robot import index_rows
from wbc.qp.problem import (
    Bound,
    DenseQP,
    Equality,
    Inequality,
    Task,
    TickContext,
    VariableLayout,
)


class QPFormulation:
    """Stacks tasks and constraints into one :class:`DenseQP` of fixed dimensions.

    Args:
        layout: the decision vector's blocks.
        tasks: least-squares terms (at least one; their sum must make H positive
            definite on the feasible set for solvers that need it, e.g. quadprog).
        equalities, inequalities, bounds: constraints.

    Dimensions are fixed here; :meth:`build` only overwrites the preallocated buffers
    and, on the first call, checks each term's shapes (a wrong shape raises
    ``ValueError`` naming the term; shapes are fixed by the protocol afterwards).
    """

    def __init__(self, layout: VariableLayout, tasks: Sequence[Task],
                 equalities: Sequence[Equality] = (), inequalities: Sequence[Inequality] = (),
                 bounds: Sequence[Bound] = ()) -> None:
        if not tasks:
            raise ValueError("a QP formulation needs at least one task")
        self.layout = layout
        self.tasks = tuple(tasks)
        self.equalities = tuple(equalities)
        self.inequalities = tuple(inequalities)
        self.bounds = tuple(bounds)
        n = layout.size
        for bound in self.bounds:
            idx = np.asarray(bound.indices)
            if idx.size and (idx.min() < 0 or idx.max() >= n):
                raise ValueError(f"bound {bound.name!r}: indices outside 0..{n - 1}")
        self.qp = DenseQP.zeros(n, sum(e.dim for e in self.equalities),
                                sum(c.dim for c in self.inequalities))
        weights = [np.broadcast_to(np.asarray(t.weight, float), (t.dim,)).copy()
                   for t in self.tasks]
        for t, w in zip(self.tasks, weights, strict=True):
            if (w < 0).any() or not np.isfinite(w).all():
                raise ValueError(f"task {t.name!r}: weights must be finite and >= 0, got {w}")
        # every task's rows stacked in one (rows, n) buffer, the tasks whose A moves first:
        # build() then makes H and g with a few products over all rows instead of per task
        fixed = [bool(getattr(t, "fixed_matrix", False)) for t in self.tasks]
        order = [i for i in range(len(self.tasks)) if not fixed[i]] + \
                [i for i in range(len(self.tasks)) if fixed[i]]
        rows, start = {}, 0
        for i in order:
            rows[i] = slice(start, start + self.tasks[i].dim)
            start += self.tasks[i].dim
        # evaluated in the user's order (a task may leave something in ctx for a later one)
        self._stacked = [(task, rows[i], fixed[i]) for i, task in enumerate(self.tasks)]
        self._moving_rows = sum(self.tasks[i].dim for i in order if not fixed[i])
        self._a = np.zeros((start, n))
        self._b = np.zeros(start)
        self._w = np.concatenate([weights[i] for i in order]) if order else np.zeros(0)
        self._wa = np.zeros((self._moving_rows, n))  # scratch: W A of the moving rows
        self._wb = np.zeros(start)
        self._bound_entries: dict[int, tuple[Any, slice | np.ndarray]] = {}
        self._checked = False

    def build(self, ctx: TickContext) -> DenseQP:
        """Evaluate every term at ``ctx`` and write the QP into the preallocated buffers.

        On the first call the fixed parts (the Hessian share of ``fixed_matrix`` tasks,
        the box of ``fixed`` bounds) are computed and kept; later calls start from them."""
        qp, n = self.qp, self.qp.n
        first = not self._checked
        check = _check if first else _skip
        if first:
            self._prepare_fixed(ctx)
        stacked_a, stacked_b = self._a, self._b
        for task, rows, fixed in self._stacked:
            a_mat, b_vec = task.residual(ctx)
            check(task.name, "A", a_mat, (task.dim, n))
            check(task.name, "b", b_vec, (task.dim,))
            if not fixed:
                stacked_a[rows] = a_mat
            stacked_b[rows] = b_vec
        # H = 2 (A_fixed^T W A_fixed + A_moving^T W A_moving), g = -2 A^T W b, c = b^T W b
        moving = stacked_a[:self._moving_rows]
        np.multiply(moving, self._w[:self._moving_rows, None], out=self._wa)
        np.matmul(moving.T, self._wa, out=qp.H)
        qp.H += self._fixed_hessian
        qp.H *= 2.0
        np.multiply(self._w, stacked_b, out=self._wb)
        np.matmul(self._wb, stacked_a, out=qp.g)
        qp.g *= -2.0
        qp.constant = float(stacked_b.dot(self._wb))
        row = 0
        for eq in self.equalities:
            a_mat, b_vec = eq.equality(ctx)
            check(eq.name, "A", a_mat, (eq.dim, n))
            check(eq.name, "b", b_vec, (eq.dim,))
            qp.A[row:row + eq.dim] = a_mat
            qp.b[row:row + eq.dim] = b_vec
            row += eq.dim
        row = 0
        for ineq in self.inequalities:
            c_mat, lo, hi = ineq.inequality(ctx)
            check(ineq.name, "C", c_mat, (ineq.dim, n))
            check(ineq.name, "l", lo, (ineq.dim,))
            check(ineq.name, "u", hi, (ineq.dim,))
            qp.C[row:row + ineq.dim] = c_mat
            qp.l[row:row + ineq.dim] = lo
            qp.u[row:row + ineq.dim] = hi
            row += ineq.dim
        if self._moving_bounds or first:
            qp.lb[:], qp.ub[:] = self._fixed_box
            for bound in self._moving_bounds:
                self._apply(bound, bound.bounds(ctx), check)
        self._checked = True
        return qp

    def _prepare_fixed(self, ctx: TickContext) -> None:
        """The rows and Hessian share of fixed-matrix tasks and the box of fixed bounds,
        once."""
        n = self.qp.n
        fixed_rows = self._a[self._moving_rows:]
        for task, rows, fixed in self._stacked:
            if fixed:
                a_mat, _ = task.residual(ctx)
                _check(task.name, "A", a_mat, (task.dim, n))
                self._a[rows] = a_mat
        weights = self._w[self._moving_rows:, None]
        self._fixed_hessian = fixed_rows.T @ (weights * fixed_rows)
        self.qp.lb.fill(-np.inf)
        self.qp.ub.fill(np.inf)
        fixed_bounds = [b for b in self.bounds if getattr(b, "fixed", False)]
        self._moving_bounds = [b for b in self.bounds if not getattr(b, "fixed", False)]
        for bound in fixed_bounds:
            self._apply(bound, bound.bounds(ctx), _check)
        self._fixed_box = (self.qp.lb.copy(), self.qp.ub.copy())

    def _apply(self, bound: Bound, box: tuple[np.ndarray, np.ndarray], check) -> None:
        lo, hi = box
        size = (len(bound.indices),)
        check(bound.name, "lb", lo, size)
        check(bound.name, "ub", hi, size)
        idx, qp = self._entries(bound), self.qp
        if isinstance(idx, slice):  # in place on a view (most bounds cover a block)
            np.maximum(qp.lb[idx], lo, out=qp.lb[idx])
            np.minimum(qp.ub[idx], hi, out=qp.ub[idx])
        else:
            qp.lb[idx] = np.maximum(qp.lb[idx], lo)
            qp.ub[idx] = np.minimum(qp.ub[idx], hi)

    def _entries(self, bound: Bound) -> slice | np.ndarray:
        """The bound's entries of x, a slice when they are evenly spaced; kept per bound and
        recomputed when the bound's ``indices`` is another array."""
        indices = bound.indices
        cached = self._bound_entries.get(id(bound))
        if cached is None or cached[0] is not indices:
            rows = index_rows(np.asarray(indices, dtype=int).tolist())
            cached = (indices, rows if isinstance(rows, slice) else np.asarray(rows, dtype=int))
            self._bound_entries[id(bound)] = cached
        return cached[1]


def _skip(term: str, what: str, array: np.ndarray, shape: tuple[int, ...]) -> None:
    pass


def _check(term: str, what: str, array: np.ndarray, shape: tuple[int, ...]) -> None:
    if np.shape(array) != shape:
        raise ValueError(f"QP term {term!r}: {what} has shape {np.shape(array)}, "
                         f"expected {shape}")

"""The QP layer's data model: decision layout, task/constraint protocols, one dense QP.

A QP allocator is written as *terms* on a decision vector ``x`` (for example joint
efforts, or joint accelerations stacked with efforts):

* a :class:`Task` is a weighted least-squares term ``||A x - b||^2_W`` (W diagonal);
* an :class:`Equality` is ``A x = b``;
* an :class:`Inequality` is ``l <= C x <= u`` (rows may use +-inf);
* a :class:`Bound` is ``lb <= x[indices] <= ub`` on some entries of ``x`` (the solver's
  native box constraints where it has them).

Each term receives a :class:`TickContext` (the measured state, the command and whatever
the allocator precomputed for the tick) and returns arrays of fixed shape. The
:class:`QPFormulation` stacks all terms into ONE :class:`DenseQP` whose buffers are
allocated once, at construction, and overwritten in place every tick:

    minimize    1/2 x^T H x + g^T x  (+ constant)
    subject to  A x = b,   l <= C x <= u,   lb <= x <= ub

with H = 2 sum_i A_i^T W_i A_i, g = -2 sum_i A_i^T W_i b_i and constant
sum_i b_i^T W_i b_i, so that the objective value equals the summed task costs.

The split mirrors the usual whole-body-control libraries: tasks and limits are small
objects that only know how to linearize themselves at the current state; the
formulation only stacks; the solver (``wbc.qp.solvers``) only solves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from robots.kinematics import Kinematics, TaskKinematics
from robots.robot import Robot, index_rows


@dataclass(frozen=True)
class VariableLayout:
    """Named contiguous blocks of the decision vector, e.g. ``(("a", 2), ("tau", 2))``.

    Units are those of the block (joint accelerations [m/s^2 or rad/s^2], efforts
    [N or N m], task forces [N], ...).
    """

    blocks: tuple[tuple[str, int], ...]

    def __post_init__(self) -> None:
        names = [name for name, _ in self.blocks]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate block names in {names}")
        if any(size < 0 for _, size in self.blocks):
            raise ValueError(f"block sizes must be >= 0: {self.blocks}")

    @property
    def size(self) -> int:
        """Length n of the decision vector."""
        return sum(size for _, size in self.blocks)

    def slice(self, name: str) -> slice:
        """Slice of block ``name`` in the decision vector."""
        start = 0
        for block, size in self.blocks:
            if block == name:
                return slice(start, start + size)
            start += size
        raise KeyError(f"no block {name!r} in {[b for b, _ in self.blocks]}")

    def indices(self, name: str) -> np.ndarray:
        """Integer indices of block ``name``."""
        s = self.slice(name)
        return np.arange(s.start, s.stop)


@dataclass
class TickContext:
    """What a task or constraint may read at one control tick (filled by the allocator).

    Attributes:
        robot: the controller's model (nominal masses; not the plant's).
        kin: the tick's kinematics of that model at the measured (q, v): frame poses,
            Jacobians and Jdot v by frame name; M and h on demand.
        force: commanded task-space force F [N], world frame.
        mass_matrix: M(q) of the controller's model, (nv, nv), or None if not needed.
        nonlinear_effects: h(q, v) = C v + g of the controller's model, (nv,), or None.
        extras: per-tick quantities an allocator precomputes for its terms (by name).
    """

    robot: Robot
    kin: Kinematics
    force: np.ndarray
    mass_matrix: np.ndarray | None = None
    nonlinear_effects: np.ndarray | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def q(self) -> np.ndarray:
        """Measured generalized position (Pinocchio ordering)."""
        return self.kin.q

    @property
    def v(self) -> np.ndarray:
        """Measured generalized velocity [m/s, rad/s]."""
        return self.kin.v

    @property
    def task(self) -> TaskKinematics:
        """The task point's position [m], velocity, Jacobian and Jdot v [m/s^2]."""
        return self.kin.task


@runtime_checkable
class Task(Protocol):
    """A weighted least-squares term ``sum_j weight_j (A x - b)_j^2``.

    Attributes:
        name: label used in error messages.
        dim: number of rows of A (fixed for the life of the formulation).
        weight: scalar or per-row weights (dim,), >= 0 [1 / unit of b squared].
        fixed_matrix: optional; True when A is the same at every tick (only b moves):
            the formulation then computes its Hessian share once.
    """

    name: str
    dim: int
    weight: float | np.ndarray

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) with A of shape (dim, n) and b of shape (dim,) at this tick."""
        ...


@runtime_checkable
class Equality(Protocol):
    """Equality constraint ``A x = b`` with ``dim`` rows."""

    name: str
    dim: int

    def equality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """(A, b), shapes (dim, n) and (dim,)."""
        ...


@runtime_checkable
class Inequality(Protocol):
    """Two-sided linear inequality ``l <= C x <= u`` with ``dim`` rows (+-inf allowed)."""

    name: str
    dim: int

    def inequality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, l, u), shapes (dim, n), (dim,), (dim,)."""
        ...


@runtime_checkable
class Bound(Protocol):
    """Box ``lb <= x[indices] <= ub`` on some decision entries (+-inf allowed).

    Several bounds on the same entry intersect (the tightest one wins). A bound with an
    attribute ``fixed = True`` returns the same (lb, ub) at every tick and is applied once.
    """

    name: str
    indices: np.ndarray

    def bounds(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub), each of shape (len(indices),)."""
        ...


@dataclass
class DenseQP:
    """One dense QP, 1/2 x^T H x + g^T x + constant s.t. A x = b, l <= C x <= u, lb <= x <= ub.

    All arrays are allocated once (:meth:`zeros`) and overwritten in place.
    """

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    l: np.ndarray  # noqa: E741 - the conventional name
    u: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    constant: float = 0.0
    _blocks: tuple[np.ndarray, ...] | None = field(default=None, repr=False, compare=False)
    _scratch: np.ndarray | None = field(default=None, repr=False, compare=False)

    @classmethod
    def zeros(cls, n: int, n_eq: int, n_in: int) -> DenseQP:
        """Buffers for n variables, n_eq equalities and n_in inequalities.

        The matrices and right-hand sides are views into one contiguous block, the lower
        and the upper bounds into two more, so that :meth:`is_finite` is three sums."""
        sizes = [n * n, n, n_eq * n, n_eq, n_in * n]
        data = np.zeros(sum(sizes))
        h, g, a, b, c = np.split(data, np.cumsum(sizes)[:-1])
        lower, upper = np.full(n_in + n, -np.inf), np.full(n_in + n, np.inf)
        qp = cls(H=h.reshape(n, n), g=g, A=a.reshape(n_eq, n), b=b, C=c.reshape(n_in, n),
                 l=lower[:n_in], u=upper[:n_in], lb=lower[n_in:], ub=upper[n_in:])
        qp._blocks = (data, lower, upper)
        qp._scratch = np.zeros(n_in + n)
        return qp

    @property
    def n(self) -> int:
        """Number of decision variables."""
        return self.g.shape[0]

    @property
    def n_eq(self) -> int:
        """Number of equality rows."""
        return self.b.shape[0]

    @property
    def n_in(self) -> int:
        """Number of general inequality rows."""
        return self.l.shape[0]

    def objective(self, x: np.ndarray) -> float:
        """Task cost at x: 1/2 x^T H x + g^T x + constant (= sum of weighted residuals)."""
        return float(0.5 * x.dot(self.H).dot(x) + self.g.dot(x) + self.constant)

    def is_finite(self) -> bool:
        """False when a matrix or right-hand side holds NaN or inf, or a bound holds NaN.

        Uses sums (one reduction per contiguous block of :meth:`zeros`, else per array): an
        overflowing sum of huge entries (> 1e308) also counts as not finite, which is what a
        solver would make of it too.
        """
        if self._blocks is not None:
            add = np.add.reduce
            data, lower, upper = (add(self._blocks[0]), add(self._blocks[1]),
                                  add(self._blocks[2]))
        else:
            data = self.H.sum() + self.g.sum() + self.A.sum() + self.b.sum() + self.C.sum()
            lower = self.l.sum() + self.lb.sum()  # -inf is allowed, NaN is not
            upper = self.u.sum() + self.ub.sum()
        return math.isfinite(data) and not math.isnan(lower) and not math.isnan(upper)

    def max_violation(self, x: np.ndarray) -> float:
        """Largest constraint violation at x (equality residual, inequality and box excess)."""
        n_eq, n_in = self.b.shape[0], self.l.shape[0]
        worst = 0.0
        if n_eq:
            residual = self.A.dot(x)
            residual -= self.b
            worst = float(np.maximum.reduce(np.abs(residual, out=residual)))
        if self._blocks is None:  # arrays of the caller's: one test per kind
            cx = self.C.dot(x)
            excess = np.concatenate([np.maximum(self.l - cx, cx - self.u),
                                     np.maximum(self.lb - x, x - self.ub)])
        else:  # [C x; x] against the contiguous lower [l; lb] and upper [u; ub]
            lower, upper = self._blocks[1], self._blocks[2]
            values = self._scratch
            np.dot(self.C, x, out=values[:n_in])
            values[n_in:] = x
            excess = np.maximum(lower - values, values - upper)
        if excess.shape[0]:
            worst = max(worst, float(np.maximum.reduce(excess)))
        return max(worst, 0.0)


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

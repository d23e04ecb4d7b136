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
:class:`~wbc.qp.formulation.QPFormulation` stacks all terms into ONE :class:`DenseQP`
whose buffers are allocated once, at construction, and overwritten in place every tick:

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
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from robots.kinematics import Kinematics, TaskKinematics
from robots.robot import Robot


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

"""The whole-body QP's gains and terms: the efforts as a map of the decision, the
unactuated dynamics, the effort limits, and the tasks with typed targets (the tool's
acceleration, joint-acceleration targets, the efforts' target, a frame's acceleration).

Every term follows :mod:`wbc.qp.problem`: fixed dimensions, buffers written in place. A
task's target is an attribute of the task (``task.target``), written by its owner before
the QP is assembled; no term reads another's data by name.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wbc.qp.problem import TickContext, VariableLayout
from wbc.wholebody.contacts import FORCE_BLOCK, Contact


@dataclass(frozen=True)
class WholeBodyGains:
    """Weights and gains of ``qp_wbc`` (units: weights [-] unless noted).

    Attributes:
        tool_weight, trunk_weight, posture_weight: acceleration-task weights.
        force_weight: contact-force regularization [1/N^2]. effort_weight: [1/(N m)^2].
        trunk_kp, trunk_kd: trunk pose PD [1/s^2, 1/s].
        posture_kp, posture_kd: joint posture PD towards the start configuration.
        friction: mu of the QP's (inscribed) friction pyramid [-].
        min_normal_force, max_normal_force: per stance foot [N].
        swing_weight: weight of a swing foot's acceleration task [-].
    """

    tool_weight: float = 1.0
    trunk_weight: float = 1.0
    posture_weight: float = 1e-2
    force_weight: float = 1e-5
    effort_weight: float = 1e-6
    trunk_kp: float = 400.0
    trunk_kd: float = 40.0
    posture_kp: float = 100.0
    posture_kd: float = 20.0
    friction: float = 0.6
    min_normal_force: float = 10.0
    max_normal_force: float = 1500.0
    swing_weight: float = 10.0


class EquationsOfMotion:
    """``M a + h - J_c^T f = S^T tau`` as a linear map of the decision x = [a; f]: the rows
    ``D x + d`` with ``D = [M, -J_c^T]`` (nv, n) and ``d = h`` (nv,) [N, N m].

    ``qp_wbc`` does not carry tau in its decision vector. Each actuated row of D x + d IS
    one effort, ``tau = E x + e`` (:attr:`effort_matrix`, :attr:`effort_offset`); the
    unactuated rows (a free flyer's 6) must vanish (:class:`UnactuatedDynamicsEquality`).
    The terms on efforts (:class:`EffortLimitInequality`, :class:`EffortTargetTask`) read
    the map, which the allocator writes once per tick (:meth:`update`) before assembly.

    Args:
        layout: decision layout with blocks ``"a"`` (nv) and ``"f"`` (every contact's
            forces, each at its ``force_slice``).
        actuated: the actuated entries of v, consecutive (S's rows are the unit rows at
            these indices, as :class:`~robots.robot.Robot` makes them).
        contacts: every contact of the layout (a swing foot's forces are bounded to zero,
            so its columns change nothing).
    """

    def __init__(self, layout: VariableLayout, actuated: np.ndarray,
                 contacts: Sequence[Contact]) -> None:
        self._acc = layout.slice("a")
        self.force_columns = layout.slice(FORCE_BLOCK)
        """The columns of D (and entries of x) that hold the contact forces."""
        nv = self._acc.stop - self._acc.start
        actuated = np.asarray(actuated, dtype=int)
        first = nv - len(actuated)
        if not np.array_equal(actuated, np.arange(first, nv)):
            raise ValueError(f"the actuated joints must be the last entries of v, got "
                             f"{actuated.tolist()} of {nv}")
        self.contacts = tuple(contacts)
        self.matrix = np.zeros((nv, layout.size))
        """D = [M, -J_c^T] (nv, n)."""
        self.offset = np.zeros(nv)
        """d = h (nv,) [N, N m]."""
        self.actuated, self.unactuated = slice(first, nv), slice(0, first)
        self.effort_matrix = self.matrix[self.actuated]
        """E (na, n): efforts per unit of the decision vector (a view of D's rows)."""
        self.effort_offset = self.offset[self.actuated]
        """e (na,): the efforts at x = 0, i.e. S h [N, N m] (a view)."""
        self.na = nv - first
        self._kin: object = None  # the kinematics of the latest update

    def update(self, ctx: TickContext) -> None:
        """D and d at this tick (``ctx.mass_matrix``, ``ctx.nonlinear_effects`` and the
        contact Jacobians of the controller's model). The allocator calls it in its
        ``prepare``; the terms refuse a map that was not updated for their tick."""
        self._kin = ctx.kin
        self.matrix[:, self._acc] = ctx.mass_matrix
        for c in self.contacts:
            np.negative(c.jacobian(ctx.kin).T, out=self.matrix[:, c.force_slice])
        self.offset[:] = ctx.nonlinear_effects

    def efforts(self, x: np.ndarray) -> np.ndarray:
        """tau = E x + e (na,) for a decision vector x."""
        return self.effort_matrix.dot(x) + self.effort_offset

    def is_current(self, ctx: TickContext) -> bool:
        """Whether :meth:`update` ran for ``ctx``'s kinematics."""
        return self._kin is ctx.kin

    def check_current(self, ctx: TickContext, term: str) -> None:
        """RuntimeError unless :meth:`update` ran for ``ctx``'s kinematics."""
        if self._kin is not ctx.kin:
            raise RuntimeError(f"QP term {term!r} reads the equations of motion, which were "
                               "not updated for this tick: call EquationsOfMotion.update(ctx) "
                               "in the allocator's prepare")


class UnactuatedDynamicsEquality:
    """The unactuated rows of :class:`EquationsOfMotion` (a free flyer's 6):
    ``[M_u, -J_c,u^T] x = -h_u``; no rows on a fully actuated robot."""

    def __init__(self, dynamics: EquationsOfMotion, name: str = "dynamics") -> None:
        self.name, self.dynamics = name, dynamics
        self._a = dynamics.matrix[dynamics.unactuated]
        self.dim = self._a.shape[0]
        self._b = np.zeros(self.dim)

    def equality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """The unactuated rows of the equations of motion (a view; b = -h_u)."""
        self.dynamics.check_current(ctx, self.name)
        np.negative(self.dynamics.offset[self.dynamics.unactuated], out=self._b)
        return self._a, self._b


class EffortLimitInequality:
    """``-limit <= E x + e <= limit`` (na rows; inf where a joint is unlimited) [N, N m]."""

    def __init__(self, dynamics: EquationsOfMotion, limit: np.ndarray,
                 name: str = "effort_limit") -> None:
        self.name, self.dynamics, self.dim = name, dynamics, dynamics.na
        self._limit = np.broadcast_to(np.asarray(limit, float), (self.dim,)).copy()
        self._lo, self._hi = np.zeros(self.dim), np.zeros(self.dim)

    def inequality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """C = E, l = -limit - e, u = limit - e."""
        self.dynamics.check_current(ctx, self.name)
        offset = self.dynamics.effort_offset
        np.subtract(-self._limit, offset, out=self._lo)
        np.subtract(self._limit, offset, out=self._hi)
        return self.dynamics.effort_matrix, self._lo, self._hi


class EffortTargetTask:
    """``||E x + e - target||^2`` with the target :attr:`target` (na,) [N, N m]: the
    efforts, read from the formulation's equations of motion."""

    def __init__(self, name: str = "effort_regularization") -> None:
        self.name, self.weight, self.dim = name, 1.0, 0
        self.target = np.zeros(0)
        """The efforts' target (na,) [N, N m]."""

    def bind(self, form) -> None:
        """Read the efforts' map of ``form.dynamics``."""
        self.dynamics = form.dynamics
        if self.dim != self.dynamics.na:
            self.dim = self.dynamics.na
            self.target = np.zeros(self.dim)
        self._b = np.zeros(self.dim)

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A = E, b = target - e."""
        self.dynamics.check_current(ctx, self.name)
        np.subtract(self.target, self.dynamics.effort_offset, out=self._b)
        return self.dynamics.effort_matrix, self._b


class AccelerationTargetTask:
    """``||a[indices] - target||^2`` with the target :attr:`target` (len(indices),)
    [m/s^2, rad/s^2]."""

    def __init__(self, indices: np.ndarray, name: str = "acceleration_target") -> None:
        self.name, self.weight = name, 1.0
        self.indices = np.asarray(indices, dtype=int)
        self.dim = len(self.indices)
        self.fixed_matrix = True  # A only selects accelerations
        self.target = np.zeros(self.dim)
        """The selected accelerations' target [m/s^2, rad/s^2]."""

    def bind(self, form) -> None:
        """The selection rows for ``form.layout``."""
        layout = form.layout
        self._a = np.zeros((self.dim, layout.size))
        self._a[np.arange(self.dim), layout.slice("a").start + self.indices] = 1.0

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A selects the accelerations; b is their target."""
        return self._a, self.target


class ToolAccelerationTask:
    """``||J a + Jdot v - target||^2`` of the robot's task point along its task axes, with
    the target :attr:`target` (k,) [m/s^2], world frame (``kin.task``)."""

    def __init__(self, task_dim: int, name: str = "tool") -> None:
        self.name, self.weight, self.dim = name, 1.0, task_dim
        self.target = np.zeros(task_dim)
        """The task point's desired acceleration (k,) [m/s^2], world frame."""

    def bind(self, form) -> None:
        """Buffers for ``form.layout``."""
        self._acc = form.layout.slice("a")
        self._a = np.zeros((self.dim, form.layout.size))
        self._b = np.zeros(self.dim)

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A = J on the accelerations, b = target - Jdot v."""
        task = ctx.task
        self._a[:, self._acc] = task.jacobian
        np.subtract(self.target, task.bias_acceleration, out=self._b)
        return self._a, self._b


class SwingFootTask:
    """``||J_c a + Jdot_c v - target||^2`` for a swing foot (3 rows, world [m/s^2]); all
    zeros while the foot stands or has no :attr:`target` (the QP keeps its dimensions)."""

    def __init__(self, contact: Contact) -> None:
        self.contact, self.weight, self.dim = contact, 1.0, 3
        self.name = f"swing[{contact.name}]"
        self.target: np.ndarray | None = None
        """The swing foot's desired acceleration (3,) [m/s^2, world], or None."""

    def bind(self, form) -> None:
        """Buffers for ``form.layout``."""
        self._acc = form.layout.slice("a")
        self._a = np.zeros((3, form.layout.size))
        self._b = np.zeros(3)

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A = J_c on the accelerations and b = target - Jdot_c v in swing; zeros in stance."""
        target = self.target
        if self.contact.active or target is None:
            self._a.fill(0.0)
            self._b.fill(0.0)
        else:
            self._a[:, self._acc] = ctx.kin.jacobian(self.contact.frame)
            np.subtract(target, ctx.kin.bias_acceleration(self.contact.frame), out=self._b)
        return self._a, self._b

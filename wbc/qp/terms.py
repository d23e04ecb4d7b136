"""Built-in tasks and constraints for the allocators (see :mod:`wbc.qp.problem`).

Every term owns its (A, b) buffers, writes them in place each tick and returns them;
the blocks of the decision vector it acts on are named in a
:class:`~wbc.qp.problem.VariableLayout`. Targets the allocator computes per tick are
read from ``ctx.extras`` by key, so one term class serves several allocators.
"""

from __future__ import annotations

import numpy as np

from robots.robot import Robot, index_rows
from wbc.qp.problem import TickContext, VariableLayout

FINITE_LIMIT = 1e10
"""Position limits at or beyond this magnitude count as absent (Pinocchio's default is
+-1.8e308)."""


class BlockTargetTask:
    """``||x[block] - target||^2`` with ``target = ctx.extras[key]``: a regularization.

    Args:
        layout: decision layout; ``block`` names the entries pulled towards the target.
        key: name of the target in ``ctx.extras`` (same unit as the block).
        weight: scalar or per-entry weight.
    """

    def __init__(self, layout: VariableLayout, block: str, key: str,
                 weight: float | np.ndarray = 1.0, name: str | None = None) -> None:
        self.block, self.key = layout.slice(block), key
        self.dim = self.block.stop - self.block.start
        self.name = name or f"{block}->{key}"
        self.weight = weight
        self.fixed_matrix = True  # A only selects the block
        self._a = np.zeros((self.dim, layout.size))
        self._a[:, self.block] = np.eye(self.dim)

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A selects the block; b is the current target."""
        return self._a, np.asarray(ctx.extras[self.key], float)


class RealizedForceTask:
    """``||P S^T tau - P J^T F||^2``: the task force the efforts realize vs. the command.

    P = (J J^T)^-1 J is the least-squares inverse of J^T, so ``P S^T tau`` is exactly
    :func:`wbc.allocation.force_from_efforts` of the generalized efforts S^T tau [N].
    The target is written ``P J^T F`` (= F when J has full row rank) so that
    tau = S J^T F makes the residual exactly zero even when J J^T is ill-conditioned.

    Args:
        layout: decision layout with an effort block ``block`` of length na.
        selection: S, shape (na, nv): generalized effort = S^T tau.
        task_dim: k, number of tracked task axes.
    """

    def __init__(self, layout: VariableLayout, selection: np.ndarray, task_dim: int,
                 block: str = "tau", weight: float | np.ndarray = 1.0,
                 name: str = "realized_force") -> None:
        self.name, self.weight, self.dim = name, weight, task_dim
        self.selection = np.asarray(selection, float)
        self._block = layout.slice(block)
        self._a = np.zeros((task_dim, layout.size))

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A = P S^T on the effort block, b = P J^T F."""
        task = ctx.task
        p_map = task.force_map()
        self._a[:, self._block] = p_map.dot(self.selection.T)
        return self._a, p_map.dot(ctx.force.dot(task.jacobian))


class EndEffectorAccelerationTask:
    """``||J a + Jdot v - a_des||^2`` with ``a_des = ctx.extras[key]`` [m/s^2], world frame.

    Args:
        layout: decision layout with a joint-acceleration block ``block`` of length nv.
        task_dim: k, number of tracked task axes.
    """

    def __init__(self, layout: VariableLayout, task_dim: int, block: str = "a",
                 key: str = "ee_acceleration_target", weight: float | np.ndarray = 1.0,
                 name: str = "ee_acceleration") -> None:
        self.name, self.weight, self.key, self.dim = name, weight, key, task_dim
        self._block = layout.slice(block)
        self._a = np.zeros((task_dim, layout.size))

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A = J on the acceleration block, b = a_des - Jdot v."""
        self._a[:, self._block] = ctx.task.jacobian
        target = np.asarray(ctx.extras[self.key], float)
        return self._a, target - ctx.task.bias_acceleration


class DynamicsEquality:
    """Equations of motion ``M(q) a + h(q, v) = S^T tau`` of the controller's model.

    Written as ``[M, -S^T] [a; tau] = -h``; M and h come from ``ctx.mass_matrix`` and
    ``ctx.nonlinear_effects`` (units: a [m/s^2, rad/s^2], tau [N, N m]).

    Args:
        layout: decision layout with blocks ``"a"`` (nv) and ``"tau"`` (na).
        selection: S, shape (na, nv).
    """

    def __init__(self, layout: VariableLayout, selection: np.ndarray,
                 name: str = "dynamics") -> None:
        self.name = name
        self._acc, self._tau = layout.slice("a"), layout.slice("tau")
        self.dim = self._acc.stop - self._acc.start
        self._a = np.zeros((self.dim, layout.size))
        self._a[:, self._tau] = -np.asarray(selection, float).T
        self._b = np.zeros(self.dim)

    def equality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A = [M, -S^T], b = -h."""
        if ctx.mass_matrix is None or ctx.nonlinear_effects is None:
            raise ValueError("DynamicsEquality needs ctx.mass_matrix and ctx.nonlinear_effects")
        self._a[:, self._acc] = ctx.mass_matrix
        np.negative(ctx.nonlinear_effects, out=self._b)
        return self._a, self._b


class EffortBound:
    """``-limit <= tau <= limit`` on an effort block [N or N m]; inf where unlimited."""

    def __init__(self, layout: VariableLayout, limit: np.ndarray, block: str = "tau",
                 name: str = "effort_limit") -> None:
        self.name = name
        self.fixed = True  # the same box at every tick
        self.indices = layout.indices(block)
        self._ub = np.broadcast_to(np.asarray(limit, float), self.indices.shape).copy()
        self._lb = -self._ub

    def bounds(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """Constant limits."""
        return self._lb, self._ub


class JointLimitAccelerationBound:
    """Joint position limits as acceleration bounds over a short horizon.

    For each 1-DOF joint with finite limits, the acceleration a held for ``horizon``
    seconds keeps ``q + v T + a T^2 / 2`` inside [q_min, q_max]:

        2 (q_min - q - v T) / T^2  <=  a  <=  2 (q_max - q - v T) / T^2   [rad/s^2 or m/s^2]

    The interval is never empty, but far outside a limit (or too fast to stop within T)
    it may demand more effort than the limits allow: the QP is then infeasible and the
    allocator falls back. Joints with more than one DOF (free flyers, spherical) are not
    bounded.
    """

    def __init__(self, layout: VariableLayout, robot: Robot, horizon: float = 0.05,
                 block: str = "a", name: str = "joint_limits") -> None:
        if not horizon > 0.0:
            raise ValueError(f"joint-limit horizon must be > 0 s, got {horizon!r}")
        self.name, self.horizon = name, float(horizon)
        model = robot.model
        start = layout.slice(block).start
        iq, iv = [], []
        for joint in model.joints[1:]:
            if joint.nq != 1 or joint.nv != 1:
                continue
            lo = model.lowerPositionLimit[joint.idx_q]
            hi = model.upperPositionLimit[joint.idx_q]
            if abs(lo) < FINITE_LIMIT or abs(hi) < FINITE_LIMIT:
                iq.append(joint.idx_q)
                iv.append(joint.idx_v)
        self._iq = np.asarray(iq, dtype=int)
        self.indices = start + np.asarray(iv, dtype=int)
        lower = np.asarray(model.lowerPositionLimit, float)[self._iq]
        upper = np.asarray(model.upperPositionLimit, float)[self._iq]
        self._q_min = np.where(np.abs(lower) < FINITE_LIMIT, lower, -np.inf)
        self._q_max = np.where(np.abs(upper) < FINITE_LIMIT, upper, np.inf)
        self._iv = np.asarray(iv, dtype=int)
        # read per tick: basic slices where the entries are consecutive (no copy)
        self._q_rows, self._v_rows = index_rows(iq), index_rows(iv)

    @property
    def active(self) -> bool:
        """True when the model has at least one finite position limit."""
        return self.indices.size > 0

    def bounds(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """Acceleration bounds at the measured (q, v)."""
        t = self.horizon
        drift = ctx.q[self._q_rows] + ctx.v[self._v_rows] * t
        return 2.0 * (self._q_min - drift) / t**2, 2.0 * (self._q_max - drift) / t**2

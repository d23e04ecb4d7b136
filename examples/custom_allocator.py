"""A user-written allocator on the QP layer: closest achievable force, smoothly.

It shows the two extension points of :mod:`wbc.qp`:

* a custom **task**, :class:`EffortRateTask`, ``||tau - tau_prev||^2`` (effort rate
  per control step [N or N m]), that follows the :class:`wbc.qp.Task` protocol;
* a custom **allocator**, :class:`SmoothEffortAllocator`, that subclasses
  :class:`wbc.qp.QPAllocator`, stacks built-in terms with its own, and keeps state
  (the previous efforts) between ticks.

Select it from a scenario file with::

    [controller]
    allocator = "examples.custom_allocator:SmoothEffortAllocator"
    qp_solver = "proxsuite"

The registry constructs it as ``SmoothEffortAllocator(effort_limit=..., solver=...)``.
Trade-off: the rate penalty makes the efforts lag the command. Unconstrained, with a
square J, each tick moves tau towards J^T F by the gain (P^T P + s I)^-1 P^T P
(P = J^-T, s = ``smoothness``): a first-order filter per control step. So unlike
``qp_force`` it does not return J^T F exactly, and the L1 layer must be (and is) told
the applied force.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robots.kinematics import Kinematics
from robots.robot import Robot
from wbc.allocation import AllocationResult
from wbc.qp import QPAllocator, QPFormulation, TickContext, VariableLayout
from wbc.qp.terms import EffortBound, RealizedForceTask


class EffortRateTask:
    """``weight * ||tau - tau_prev||^2`` on the effort block; tau_prev from ``ctx.extras``."""

    def __init__(self, layout: VariableLayout, weight: float) -> None:
        self.name = "effort_rate"
        self.weight = weight
        block = layout.slice("tau")
        self.dim = block.stop - block.start
        self._a = np.zeros((self.dim, layout.size))
        self._a[:, block] = np.eye(self.dim)

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A selects tau, b is the previous tick's efforts."""
        return self._a, ctx.extras["tau_prev"]


class SmoothEffortAllocator(QPAllocator):
    """Closest achievable task force with an effort-rate penalty, under effort limits.

    min_tau ||P tau - F||^2 + smoothness ||tau - tau_prev||^2  s.t. |tau| <= limit

    Args:
        effort_limit: |tau| limit per joint [N or N m], or None for the model's.
        solver: QP backend name.
        smoothness: weight of the rate penalty relative to the force error [N^2 per
            (N m)^2].
    """

    name = "smooth_effort"

    def __init__(self, effort_limit: Sequence[float] | np.ndarray | None = None,
                 solver: str = "proxsuite", smoothness: float = 10.0) -> None:
        super().__init__(effort_limit=effort_limit, solver=solver)
        self.smoothness = float(smoothness)
        self._tau_prev: np.ndarray | None = None

    def formulation(self, robot: Robot) -> QPFormulation:
        """tau block; the built-in realized-force task, our rate task, the effort box."""
        layout = VariableLayout((("tau", self.selection.shape[0]),))
        tasks = [RealizedForceTask(layout, self.selection, robot.task_dim),
                 EffortRateTask(layout, self.smoothness)]
        return QPFormulation(layout, tasks, bounds=[EffortBound(layout, self.limit)])

    def reset(self, robot: Robot) -> None:
        """Base reset, and forget the previous efforts."""
        super().reset(robot)
        self._tau_prev = None

    def prepare(self, ctx: TickContext) -> None:
        """tau_prev: last tick's efforts, or J^T F on the first tick (no rate cost)."""
        if self._tau_prev is None:
            self._tau_prev = self.selection @ (ctx.task.jacobian.T @ ctx.force)
        ctx.extras["tau_prev"] = self._tau_prev

    def allocate(self, force: np.ndarray, kin: Kinematics) -> AllocationResult:
        """Solve, then remember the efforts actually returned."""
        result = super().allocate(force, kin)
        self._tau_prev = result.tau
        return result

"""Allocation: a task-space force command becomes joint efforts.

An allocator is any object with the :class:`Allocator` protocol. The built-in
:class:`JacobianTranspose` is the paper's eq. (7), tau = J^T F_e, optionally clipped
to effort limits; the QP allocators (``wbc.qp``) implement the same protocol.

Every allocation also reports the task-space force that the efforts it returns
actually realize, ``applied_force``, so the adaptive layer can be told what reached
the plant when a limit binds (no wind-up).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from robots.robot import Robot, TaskKinematics


@dataclass(frozen=True)
class AllocationResult:
    """Output of one allocation step.

    Attributes:
        tau: joint efforts to apply, shape (nv,) [N for prismatic, N m for revolute].
        applied_force: task-space force these efforts realize, world frame [N].
        saturated: True when an effort limit changed the result.
        info: solver diagnostics (status, iterations, solve time [s], objective, ...).
    """

    tau: np.ndarray
    applied_force: np.ndarray
    saturated: bool = False
    info: dict = field(default_factory=dict)


@runtime_checkable
class Allocator(Protocol):
    """Maps a commanded task-space force to joint efforts.

    ``allocate`` is called once per control step with the controller's own kinematics
    at the measured (q, v). Implementations may keep state (warm starts, solver
    objects) between calls; ``reset`` is called once before a run.
    """

    def reset(self, robot: Robot) -> None:
        """Prepare for a run on ``robot`` (the controller's model)."""
        ...

    def allocate(
        self, force: np.ndarray, kin: TaskKinematics, q: np.ndarray, v: np.ndarray
    ) -> AllocationResult:
        """Joint efforts for task-space force ``force`` [N, world frame]."""
        ...


def force_from_efforts(jacobian: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Least-squares F with J^T F = tau: the task force that efforts ``tau`` realize."""
    return np.linalg.lstsq(jacobian.T, tau, rcond=None)[0]


class JacobianTranspose:
    """The paper's static mapping tau = J^T F (eq. 7), clipped to effort limits.

    Args:
        effort_limit: per-joint |tau| limit [N or N m]; None or inf for none. With a
            limit, efforts are clipped elementwise and ``applied_force`` is the force
            the clipped efforts realize.
    """

    name = "jt"

    def __init__(self, effort_limit: np.ndarray | None = None) -> None:
        self.effort_limit = None if effort_limit is None else np.asarray(effort_limit, float)

    def reset(self, robot: Robot) -> None:
        """Nothing to prepare: the mapping is stateless."""

    def allocate(
        self, force: np.ndarray, kin: TaskKinematics, q: np.ndarray, v: np.ndarray
    ) -> AllocationResult:
        """tau = J^T F, then clipped to the limits."""
        tau = kin.jacobian.T @ force
        if self.effort_limit is None:
            return AllocationResult(tau=tau, applied_force=force)
        clipped = np.clip(tau, -self.effort_limit, self.effort_limit)
        if np.array_equal(clipped, tau):
            return AllocationResult(tau=tau, applied_force=force)
        applied = force_from_efforts(kin.jacobian, clipped)
        return AllocationResult(tau=clipped, applied_force=applied, saturated=True)

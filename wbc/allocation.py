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

from robots.kinematics import Kinematics
from robots.robot import Robot
from wbc.null_space import NullSpacePosture, PostureGains


@dataclass(slots=True)
class AllocationResult:
    """Output of one allocation step.

    Built every control tick, so a plain slotted dataclass (a frozen one costs about a
    microsecond more per construction): treat it as read-only.

    Attributes:
        tau: efforts of the actuated joints, shape (na,) in ``robot.actuated`` order
            [N for prismatic, N m for revolute] (na = nv on a fixed or rail base).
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

    ``allocate`` is called once per control step with the tick's
    :class:`~robots.kinematics.Kinematics` of the controller's own model at the measured
    (q, v) (``kin.q``, ``kin.v``, ``kin.task``, frame lookups, M and h on demand).
    Implementations may keep state (warm starts, solver objects) between calls;
    ``reset`` is called once before a run. An allocator may also define ``after_tick()``:
    the runner calls it once the tick's efforts are out (work the next ticks need and this
    tick's efforts do not, off the path from state to efforts; ``qp_wbc`` sends its force
    MPC's problem there).
    """

    def reset(self, robot: Robot) -> None:
        """Prepare for a run on ``robot`` (the controller's model)."""
        ...

    def allocate(self, force: np.ndarray, kin: Kinematics) -> AllocationResult:
        """Actuated efforts for task-space force ``force`` [N, world frame]."""
        ...


def force_from_efforts(jacobian: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Least-squares F with J^T F = tau: the task force that efforts ``tau`` realize."""
    return np.linalg.lstsq(jacobian.T, tau, rcond=None)[0]


class JacobianTranspose:
    """The paper's static mapping tau = J^T F (eq. 7), clipped to effort limits.

    On a floating base only the actuated rows of J^T F are applied: a legged robot's
    trunk cannot be pushed by its own joints, so this is not a whole-body controller
    there (use ``qp_wbc``). On a redundant arm (more joints than task axes) the efforts
    of a posture held in the task's null space are added
    (:class:`~wbc.null_space.NullSpacePosture`): they change no task acceleration, and
    without them the null space drifts.

    Args:
        effort_limit: per-joint |tau| limit [N or N m]; None or inf for none. With a
            limit, efforts are clipped elementwise and ``applied_force`` is the force
            the clipped efforts realize.
        posture: the null-space posture's gains (redundant arms only).
    """

    name = "jt"

    def __init__(self, effort_limit: np.ndarray | None = None,
                 posture: PostureGains | None = None) -> None:
        self.effort_limit = None if effort_limit is None else np.asarray(effort_limit, float)
        self._selection: np.ndarray | None = None
        self.posture = NullSpacePosture(posture)

    def reset(self, robot: Robot) -> None:
        """Remember which joints are actuated (all of them on a fixed or rail base) and
        whether the robot is redundant."""
        self._selection = None if robot.na == robot.model.nv else robot.actuated
        self.posture.reset(robot)

    def _generalized(self, tau: np.ndarray, nv: int) -> np.ndarray:
        if self._selection is None:
            return tau
        out = np.zeros(nv)
        out[self._selection] = tau
        return out

    def allocate(self, force: np.ndarray, kin: Kinematics) -> AllocationResult:
        """tau = S J^T F (+ the null-space posture on a redundant arm), then clipped to
        the limits."""
        jacobian = kin.task.jacobian
        tau = force.dot(jacobian)  # J^T F
        redundant = self.posture.active
        if redundant:
            tau = tau + self.posture.torque(kin)
        if self._selection is not None:
            tau = tau[self._selection]
        if self.effort_limit is None:
            clipped = tau
        else:
            clipped = np.clip(tau, -self.effort_limit, self.effort_limit)
        saturated = clipped is not tau and not np.array_equal(clipped, tau)
        if not saturated and self._selection is None:
            return AllocationResult(tau=tau, applied_force=force)
        generalized = self._generalized(clipped, jacobian.shape[1])
        applied = (self.posture.task_force(kin, generalized) if redundant
                   else force_from_efforts(jacobian, generalized))
        return AllocationResult(tau=clipped, applied_force=applied, saturated=saturated)

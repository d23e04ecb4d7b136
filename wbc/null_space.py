"""A posture held in the task's null space, so that a redundant arm cannot drift.

The paper's mapping tau = J^T F commands the task and nothing else: on an arm with more
joints than task axes (a Panda: 7 for 3) the remaining motions, the null space, are
driven only by gravity and the arm drifts until it diverges. :class:`NullSpacePosture`
adds the efforts of a joint posture PD (with the model's h, so the null space holds
against gravity) projected onto the dynamically consistent null space of J::

    tau_0 = M (kp (q_0 - q) - kd v) + h,     tau_null = N^T tau_0,
    N^T = I - J^T Lambda J M^-1,             Lambda = (J M^-1 J^T)^-1

(M, h: the controller's model; q_0: the configuration of the run's first tick). Since
J M^-1 N^T = 0, ``tau_null`` changes no task acceleration: the task sees exactly the
paper's mapping, and the force the efforts realize in the task is Lambda J M^-1 tau
(:meth:`NullSpacePosture.task_force`: F for tau = J^T F + tau_null). On a robot whose
joints all serve the task (a square J, as the paper's) N^T = 0 and nothing is added; on
a floating base it is not used (``qp_wbc`` holds a legged robot's posture in its QP).

Used by the fixed-base allocators ``jt``, ``qp_force`` and ``qp_dynamics``
(:mod:`wbc.allocation`, :mod:`wbc.qp.allocators`); ``qp_wbc`` has a posture task of its
own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.kinematics import Kinematics
from robots.linalg import spd_solve
from robots.robot import Robot


@dataclass(frozen=True)
class PostureGains:
    """The null-space posture PD, as accelerations.

    Attributes:
        kp: stiffness [1/s^2]. kd: damping [1/s].
    """

    kp: float = 100.0
    kd: float = 20.0


def is_redundant(robot: Robot) -> bool:
    """True for a fully actuated robot (fixed base or rail) with more joints than task
    axes: the robots whose null space J^T F leaves uncontrolled."""
    return (not robot.floating_base and robot.na == robot.model.nv
            and robot.model.nv > robot.task_dim)


class NullSpacePosture:
    """The posture efforts of the module docstring for one run.

    Args:
        gains: the posture PD (:class:`PostureGains`).
    """

    def __init__(self, gains: PostureGains | None = None) -> None:
        self.gains = gains or PostureGains()
        self.active = False
        """Whether the run's robot is redundant (:func:`is_redundant`)."""
        self._model: pin.Model | None = None
        self._q0: np.ndarray | None = None
        self._map: tuple[Kinematics | None, np.ndarray | None] = (None, None)

    def reset(self, robot: Robot) -> None:
        """Start a run on ``robot``: active when it is redundant; q_0 is taken at the
        first tick."""
        self.active = is_redundant(robot)
        self._model = robot.model
        self._q0 = None
        self._map = (None, None)

    def force_map(self, kin: Kinematics) -> np.ndarray:
        """:func:`task_force_map` at ``kin``, computed once per tick (the posture, the
        allocator's QP and its applied force all read it)."""
        tick, cached = self._map
        if tick is not kin or cached is None:
            cached = task_force_map(kin)
            self._map = (kin, cached)
        return cached

    def torque(self, kin: Kinematics) -> np.ndarray:
        """tau_null = N^T tau_0 = tau_0 - J^T (Lambda J M^-1 tau_0) (nv,) [N m] at this tick
        (call only when :attr:`active`)."""
        if self._q0 is None:
            self._q0 = kin.q.copy()
        g = self.gains
        m, h = kin.mass_matrix(), kin.nonlinear_effects()
        tau0 = m.dot(g.kp * pin.difference(self._model, kin.q, self._q0) - g.kd * kin.v) + h
        return tau0 - kin.task.jacobian.T.dot(self.force_map(kin).dot(tau0))

    def task_force(self, kin: Kinematics, generalized: np.ndarray) -> np.ndarray:
        """Lambda J M^-1 tau [N]: the task force whose paper mapping gives the task
        acceleration of the generalized efforts ``generalized`` (dynamically consistent;
        the least-squares force of J^T for a square J)."""
        return self.force_map(kin).dot(generalized)


def task_force_map(kin: Kinematics) -> np.ndarray:
    """Lambda J M^-1 (k, nv): generalized efforts to the task force they realize,
    dynamically consistent (see the module docstring)."""
    jac = kin.task.jacobian
    minv_jt = spd_solve(kin.mass_matrix(), jac.T)  # M^-1 J^T; (M^-1 J^T)^T = J M^-1
    return spd_solve(jac.dot(minv_jt), minv_jt.T)

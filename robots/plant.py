"""The simulated plant without contacts: Pinocchio forward dynamics (ABA) with pushes.

For fixed and rail-mounted robots (no ground contacts; a floating-base robot standing on
its feet uses :mod:`robots.contact_plant`). The control loop holds the efforts constant
over one control period (zero-order hold); the plant integrates the rigid-body dynamics
over that period with ``substeps`` steps of the chosen integrator. External forces are
functions of time, evaluated at every integrator stage, so a sinusoidal push is not
sampled at the control rate.

Effort limits belong to the plant: a real actuator saturates whatever the controller
asks, so :meth:`Plant.step` clips the actuated efforts to ``effort_limit`` and reports
what it applied (:attr:`Plant.applied_effort`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.robot import Robot

INTEGRATORS = ("rk4", "semi_implicit_euler")

PushForce = Callable[[float], np.ndarray]
"""World-frame force [N] (shape (3,)) on the base joint at time t [s]."""


@dataclass
class PlantState:
    """Generalized position q, velocity v and time t [s] of the plant."""

    q: np.ndarray
    v: np.ndarray
    t: float = 0.0


class Plant:
    """Integrates M(q) a + h(q, v) = S^T tau + J_base^T f_push with Pinocchio's ABA.

    Args:
        robot: the plant's model (its masses are the true ones).
        q0, v0: initial state.
        integrator: ``"rk4"`` (default) or ``"semi_implicit_euler"``.
        substeps: integrator steps per call of :meth:`step`.
        push: world-frame force on the base joint as a function of time, or None.
        effort_limit: |effort| per actuated joint [N or N m] (na,); None uses
            ``robot.effort_limit`` (the URDF's, inf where unlimited).
    """

    def __init__(
        self,
        robot: Robot,
        q0: np.ndarray,
        v0: np.ndarray | None = None,
        integrator: str = "rk4",
        substeps: int = 2,
        push: PushForce | None = None,
        effort_limit: np.ndarray | None = None,
    ) -> None:
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps!r}")
        self.robot = robot
        self.integrator = integrator
        self.substeps = int(substeps)
        self.push = push
        nv = robot.model.nv
        self.state = PlantState(np.asarray(q0, float).copy(),
                                np.zeros(nv) if v0 is None else np.asarray(v0, float).copy())
        limit = robot.effort_limit if effort_limit is None else np.asarray(effort_limit, float)
        if limit.shape != (robot.na,):
            raise ValueError(f"effort_limit needs {robot.na} entries, got {limit.shape}")
        self.effort_limit = limit
        self._limited = bool(np.isfinite(limit).any())
        self._full = robot.na == nv
        self.applied_effort = np.zeros(robot.na)
        """The actuated efforts of the latest step, after the actuator limits [N, N m]."""
        self._fext = pin.StdVec_Force()
        for _ in range(robot.model.njoints):
            self._fext.append(pin.Force.Zero())

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t: float) -> np.ndarray:
        """Joint acceleration a = ABA(q, v, tau, f_push(t))."""
        model, data = self.robot.model, self.robot.data
        if self.push is None:
            return pin.aba(model, data, q, v, tau)
        jid = self.robot.base_joint_id
        pin.forwardKinematics(model, data, q)
        rot = data.oMi[jid].rotation
        self._fext[jid] = pin.Force(rot.T @ self.push(t), np.zeros(3))
        return pin.aba(model, data, q, v, tau, self._fext)

    def actuate(self, tau: np.ndarray) -> np.ndarray:
        """Generalized efforts S^T clip(tau) (nv,) for actuated efforts ``tau`` (na,)."""
        if self._limited:
            tau = np.clip(tau, -self.effort_limit, self.effort_limit)
        self.applied_effort = tau
        if self._full:
            return tau
        generalized = np.zeros(self.robot.model.nv)
        generalized[self.robot.actuated] = tau
        return generalized

    def step(self, tau: np.ndarray, dt: float) -> PlantState:
        """Advance by ``dt`` [s] with actuated efforts ``tau`` (na,) held constant (clipped
        to the actuator limits); returns the new state."""
        tau = self.actuate(np.asarray(tau, float))
        h = dt / self.substeps
        q, v, t = self.state.q, self.state.v, self.state.t
        model = self.robot.model
        for _ in range(self.substeps):
            if self.integrator == "rk4":
                q, v = self._rk4(q, v, tau, t, h)
            else:
                v = v + h * self.acceleration(q, v, tau, t)
                q = pin.integrate(model, q, v * h)
            t += h
        self.state = PlantState(q, v, t)
        return self.state

    def _rk4(self, q, v, tau, t, h):
        model = self.robot.model
        a1 = self.acceleration(q, v, tau, t)
        v2 = v + 0.5 * h * a1
        q2 = pin.integrate(model, q, 0.5 * h * v)
        a2 = self.acceleration(q2, v2, tau, t + 0.5 * h)
        v3 = v + 0.5 * h * a2
        q3 = pin.integrate(model, q, 0.5 * h * v2)
        a3 = self.acceleration(q3, v3, tau, t + 0.5 * h)
        v4 = v + h * a3
        q4 = pin.integrate(model, q, h * v3)
        a4 = self.acceleration(q4, v4, tau, t + h)
        dq = (v + 2.0 * v2 + 2.0 * v3 + v4) * (h / 6.0)
        dv = (a1 + 2.0 * a2 + 2.0 * a3 + a4) * (h / 6.0)
        return pin.integrate(model, q, dq), v + dv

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
from functools import partial

import numpy as np
import pinocchio as pin

from robots.robot import Robot

INTEGRATORS = ("rk4", "semi_implicit_euler")

PushForce = Callable[[float], np.ndarray]
"""World-frame force [N] (shape (3,)) on the base joint at time t [s]."""


@dataclass(slots=True)
class PlantState:
    """Generalized position q, velocity v and time t [s] of the plant.

    Built every control tick, so a plain slotted dataclass (a frozen one costs about a
    microsecond more per construction): treat it as read-only.
    """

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
        self._model, self._data = robot.model, robot.data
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
        self._push_rotation = _constant_rotation_t(robot.model, robot.base_joint_id)
        self._rk_acc = np.empty((4, nv))
        self._rk_vel = np.empty((4, nv))
        self._integrate = partial(pin.integrate, robot.model)

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t: float) -> np.ndarray:
        """Joint acceleration a = ABA(q, v, tau, f_push(t)) (nv,)."""
        model, data = self._model, self._data
        if self.push is None:
            return pin.aba(model, data, q, v, tau)
        jid = self.robot.base_joint_id
        if self._push_rotation is None:
            pin.forwardKinematics(model, data, q)
            rotation_t = data.oMi[jid].rotation.T
        else:
            rotation_t = self._push_rotation
        self._fext[jid].linear = rotation_t.dot(self.push(t))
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
        """One RK4 step on the configuration manifold (``pin.integrate``), efforts held."""
        return rk4_step(self.acceleration, q, v, tau, h, (t, t + 0.5 * h, t + h),
                        self._integrate, self._rk_vel, self._rk_acc)


def rk4_step(acceleration: Callable[..., np.ndarray], q: np.ndarray, v: np.ndarray,
             effort: np.ndarray, h: float, stages: tuple, integrate: Callable[..., np.ndarray],
             vel: np.ndarray, acc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One classical RK4 step of q' = v, v' = ``acceleration(q, v, effort, stage)`` over
    ``h`` [s], the efforts held.

    ``stages`` is what the acceleration needs at t, t + h/2 and t + h (the plant's clock,
    or a batch's pushes at those times). ``integrate(q, dq)`` moves a configuration by a
    velocity times a time (``pin.integrate`` on a manifold, ``np.add`` on a vector space;
    arrays of any shape, e.g. (B, nv) for a batch). The stage velocities and accelerations
    go to the rows of the (4, *v.shape) buffers ``vel`` and ``acc``; the weighted sums
    (h/6) [1, 2, 2, 1] are one dot each. The callables are passed as they are (the plant's
    own method, ``pin.integrate`` bound once to the model), with no closure per call: this
    runs twice a control tick."""
    start, middle, end = stages
    half = 0.5 * h
    vel[0] = v
    acc[0] = a = acceleration(q, v, effort, start)
    vel[1] = v2 = v + half * a
    acc[1] = a = acceleration(integrate(q, half * v), v2, effort, middle)
    vel[2] = v3 = v + half * a
    acc[2] = a = acceleration(integrate(q, half * v2), v3, effort, middle)
    vel[3] = v4 = v + h * a
    acc[3] = acceleration(integrate(q, h * v3), v4, effort, end)
    weights = _RK4_WEIGHTS * (h / 6.0)
    if v.ndim == 1:
        return integrate(q, weights.dot(vel)), v + weights.dot(acc)
    shape = v.shape
    return (integrate(q, weights.dot(vel.reshape(4, -1)).reshape(shape)),
            v + weights.dot(acc.reshape(4, -1)).reshape(shape))


_RK4_WEIGHTS = np.array([1.0, 2.0, 2.0, 1.0])
_TRANSLATING_JOINTS = {"JointModelPX", "JointModelPY", "JointModelPZ",
                       "JointModelPrismaticUnaligned"}


def _constant_rotation_t(model: pin.Model, joint_id: int) -> np.ndarray | None:
    """world_R_joint^T of ``joint_id`` if no joint on its chain rotates (fixed, prismatic
    and rail roots), else None (then it is recomputed at every stage)."""
    for jid in model.supports[joint_id][1:]:
        if model.joints[jid].shortname() not in _TRANSLATING_JOINTS:
            return None
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    return data.oMi[joint_id].rotation.T.copy()

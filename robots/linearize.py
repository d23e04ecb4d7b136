"""Linearization of a :class:`~robots.robot.Robot` plant about a rest configuration.

The plant is M(q) a + h(q, v) = tau + J_b(q)^T f_push with the paper's allocation
tau = J(q)^T u (eq. 7), u the task-space force [N, world frame]. About a rest point
(q0, v = 0) held by the equilibrium force u* = J(q0)^-T g(q0) (least squares when J is
not square) the deviation state x = [dq; dv] (dq in the tangent space, nv entries)
obeys

    x' = A x + B du + B_push f_push,       dX = C x,

with X = [p_1, v_1, p_2, v_2, ...] the interleaved task state (dp = J dq and, at v = 0,
dpdot = J dv). Two forms of the input are kept, because an actuator delay can sit
either before or after the J(q)^T mapping:

* task-force input: A = A_tau + B_tau [K_alloc, 0], B = B_tau J(q0)^T;
* effort input: tau = J(q)^T u linearizes to dtau = J(q0)^T du + K_alloc dq with
  K_alloc = d(J(q)^T u*)/dq, and the plant is x' = A_tau x + B_tau dtau.

Pinocchio's ``computeABADerivatives`` gives da/dq, da/dv (at fixed tau) and M^-1; only
K_alloc is a central finite difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.robot import Robot


@dataclass(frozen=True)
class LinearPlant:
    """A plant linearized about a rest configuration (v = 0).

    State x = [dq; dv] (tangent-space position deviation [m or rad], velocity [m/s or
    rad/s]); k task axes, nv joint velocities. All matrices continuous-time.

    Attributes:
        q0: rest configuration (nq,) [m, rad].
        u_eq: equilibrium task force u* = J^-T g(q0) (k,) [N].
        x_task0: task state X at the rest point, interleaved (2k,) [m, m/s].
        jacobian: J(q0), d p / d v (k, nv).
        a: (2nv, 2nv) dynamics with the task force as input [1/s, 1/s^2 blocks].
        b: (2nv, k) task-force input matrix [(m/s^2 or rad/s^2) per N].
        c: (2k, 2nv) measurement dX = C x.
        a_tau: (2nv, 2nv) dynamics at constant joint efforts.
        b_tau: (2nv, nv) effort input matrix (the lower block is M(q0)^-1).
        k_alloc: d(J(q)^T u*)/dq (nv, nv) [N m/rad, N/m, ...]: how the allocation's
            efforts change with configuration at constant force u*.
        b_push: (2nv, 3) input matrix of a world-frame force on the base joint [per N],
            or None.
    """

    q0: np.ndarray
    u_eq: np.ndarray
    x_task0: np.ndarray
    jacobian: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    a_tau: np.ndarray
    b_tau: np.ndarray
    k_alloc: np.ndarray
    b_push: np.ndarray | None = None

    @property
    def nv(self) -> int:
        """Number of joint velocities."""
        return self.jacobian.shape[1]

    @property
    def k(self) -> int:
        """Number of task axes (inputs of the task-force form)."""
        return self.jacobian.shape[0]

    def effort_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(W_x, W_u) with dtau = W_x x + W_u du: the linearized allocation J(q)^T u."""
        w_x = np.hstack([self.k_alloc, np.zeros((self.nv, self.nv))])
        return w_x, self.jacobian.T.copy()


def _jt_times(robot: Robot, q: np.ndarray, force: np.ndarray) -> np.ndarray:
    kin = robot.task_kinematics(q, np.zeros(robot.model.nv))
    return kin.jacobian.T @ force


def linearize(
    robot: Robot, q0: np.ndarray, eps: float = 1e-6, include_push: bool = True
) -> LinearPlant:
    """Linearize ``robot`` about rest configuration ``q0`` held by u* = J^-T g(q0).

    Args:
        robot: the plant's model (its true masses).
        q0: configuration (nq,) [m, rad].
        eps: central-difference step for K_alloc = d(J^T u*)/dq [tangent units].
        include_push: also return B_push for a world-frame force on ``robot.base_joint``.
    """
    model, nv = robot.model, robot.model.nv
    q0 = np.asarray(q0, float).copy()
    if q0.shape != (model.nq,):
        raise ValueError(f"q0 must have shape ({model.nq},), got {q0.shape}")
    zero = np.zeros(nv)
    kin = robot.task_kinematics(q0, zero)
    jac = kin.jacobian
    g = robot.gravity(q0)
    u_eq = np.linalg.lstsq(jac.T, g, rcond=None)[0]
    tau_eq = jac.T @ u_eq

    data = model.createData()
    da_dq, da_dv, minv = pin.computeABADerivatives(model, data, q0, zero, tau_eq)
    minv = np.triu(minv) + np.triu(minv, 1).T

    k_alloc = np.empty((nv, nv))
    for i in range(nv):
        step = np.zeros(nv)
        step[i] = eps
        plus = _jt_times(robot, pin.integrate(model, q0, step), u_eq)
        minus = _jt_times(robot, pin.integrate(model, q0, -step), u_eq)
        k_alloc[:, i] = (plus - minus) / (2.0 * eps)

    a_tau = np.block([[np.zeros((nv, nv)), np.eye(nv)], [da_dq, da_dv]])
    b_tau = np.vstack([np.zeros((nv, nv)), minv])
    a = a_tau + b_tau @ np.hstack([k_alloc, np.zeros((nv, nv))])
    b = b_tau @ jac.T

    k = jac.shape[0]
    c = np.zeros((2 * k, 2 * nv))
    c[0::2, :nv] = jac
    c[1::2, nv:] = jac

    b_push = None
    if include_push:
        pin.computeJointJacobians(model, data, q0)
        j_base = pin.getJointJacobian(model, data, robot.base_joint_id,
                                      pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        b_push = np.vstack([np.zeros((nv, 3)), minv @ j_base.T])
    return LinearPlant(q0=q0, u_eq=u_eq, x_task0=kin.state, jacobian=jac, a=a, b=b, c=c,
                       a_tau=a_tau, b_tau=b_tau, k_alloc=k_alloc, b_push=b_push)

"""``qp_wbc``: the whole-body QP with contacts that realizes the L1-augmented tool command.

Decision x = [a (nv); tau (na); f (3 nc)], forces world frame [N]. Problem::

    min   w_tool ||J a + Jdot v - a_des||^2 + w_trunk ||a_base - a_ref,base||^2
          + w_post ||a_joints - a_ref,joints||^2 + sum_c w_f ||f_c - f_ref,c||^2
          + w_tau ||tau - tau_ref||^2
    s.t.  M(q) a + h(q, v) = S^T tau + sum_c J_c^T f_c          (floating-base dynamics)
          J_c a + Jdot_c v = 0              for every stance foot c
          |f_x|, |f_y| <= mu/sqrt(2) f_z,   f_min <= f_z <= f_max  (swing feet: f = 0)
          -limit <= tau <= limit,           joint limits as acceleration bounds

with the controller's model (its expected object mass). The contacts are
:class:`~wbc.qp.contacts.PointContact` objects; every term has fixed dimensions.

**The tool sees exactly the paper's mapping.** The command F becomes the tool
acceleration the paper's tau = J^T F would give the manipulator (the joints that carry
the tool: rail + arm, or the arm on a legged trunk) with the rest of the robot held::

    a_des = J_m M_mm^-1 (J_m^T F - h_m) + Jdot v

(M_mm, h_m, J_m: the manipulator's rows and columns). On a fixed or rail base this is
exactly J M^-1 (J^T F - h) + Jdot v. The trunk and posture targets are made consistent
with it: a PD reference a_post (trunk pose, joint posture) is projected onto
{a : J_c a = -Jdot_c v, J a = a_des - Jdot v} in the metric of the task weights
(a_ref = a_post + W^-1 A^T (A W^-1 A^T)^-1 (b - A a_post), W = trunk_weight on the
free-flyer rows and posture_weight elsewhere, so the arm rather than the trunk reaches), and the
force and effort references are the least-norm forces that carry a_ref. So
x_ref = (a_ref, tau_ref, f_ref) zeroes every task and meets every equality: with no bound
active it IS the QP's solution, and the tool acceleration equals a_des exactly (a test).
When a bound binds, the weights decide the compromise.

**No wind-up.** ``applied_force`` is the F whose paper mapping gives the tool acceleration
the solution commits to, F = (J_m M_mm^-1 J_m^T)^-1 (J a + Jdot v - Jdot v + J_m M_mm^-1 h_m);
it equals the command when nothing binds.

**Failure.** If the QP fails (status, NaN, exception, violation), the allocator applies
tau_ref clipped to the limits -- the consistent reference, whose contact forces hold the
stance -- never plain J^T F; each such tick is logged and counted.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.kinematics import TaskKinematics
from robots.robot import Robot
from wbc.allocation import AllocationResult
from wbc.qp.allocators import QPAllocator
from wbc.qp.contacts import FORCE_BLOCK, PointContact
from wbc.qp.problem import QPFormulation, TickContext, VariableLayout
from wbc.qp.solvers import DEFAULT_SOLVER, SolveResult
from wbc.qp.terms import (
    BlockTargetTask,
    EffortBound,
    EndEffectorAccelerationTask,
    JointLimitAccelerationBound,
)

logger = logging.getLogger(__name__)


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


@dataclass(frozen=True)
class TrunkSway:
    """Trunk reference about its start pose: z0 + h sin(w t), roll/pitch = A sin(w t).

    Attributes:
        height_amplitude: h [m]. roll_amplitude_deg, pitch_amplitude_deg: [deg].
        frequency: w / 2 pi [Hz].
    """

    height_amplitude: float = 0.0
    roll_amplitude_deg: float = 0.0
    pitch_amplitude_deg: float = 0.0
    frequency: float = 0.0

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(dz, ddz, dddz) [m, m/s, m/s^2] and (roll, pitch, their rates, accels) [rad]."""
        w = 2.0 * math.pi * self.frequency
        s, c = math.sin(w * t), math.cos(w * t)
        height = self.height_amplitude * np.array([s, w * c, -w * w * s])
        angles = np.radians([self.roll_amplitude_deg, self.pitch_amplitude_deg])
        return height, angles * s, angles * (w * c), angles * (-w * w * s)


class ContactDynamicsEquality:
    """``M a + h = S^T tau + J_c^T f`` written ``[M, -S^T, -J_c^T] x = -h`` (nv rows)."""

    def __init__(self, layout: VariableLayout, selection: np.ndarray,
                 contacts: Sequence[PointContact], name: str = "dynamics") -> None:
        self.name, self.contacts = name, tuple(contacts)
        self._acc, self._f = layout.slice("a"), layout.slice(FORCE_BLOCK)
        self.dim = self._acc.stop - self._acc.start
        self._a = np.zeros((self.dim, layout.size))
        self._a[:, layout.slice("tau")] = -np.asarray(selection, float).T
        self._b = np.zeros(self.dim)

    def equality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """Rows of the controller model's equations of motion."""
        self._a[:, self._acc] = ctx.mass_matrix
        start = self._f.start
        for c in self.contacts:
            self._a[:, start + 3 * c.index:start + 3 * c.index + 3] = -ctx.kin.jacobian(c.frame).T
        np.negative(ctx.nonlinear_effects, out=self._b)
        return self._a, self._b


class AccelerationTargetTask:
    """``||a[indices] - target[indices]||^2`` with the target ``ctx.extras[key]`` (nv,)."""

    def __init__(self, layout: VariableLayout, indices: np.ndarray, key: str, weight: float,
                 name: str) -> None:
        self.name, self.key, self.weight = name, key, weight
        self._idx = np.asarray(indices, dtype=int)
        self.dim = len(self._idx)
        self.fixed_matrix = True  # A only selects accelerations
        self._a = np.zeros((self.dim, layout.size))
        self._a[np.arange(self.dim), layout.slice("a").start + self._idx] = 1.0

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A selects the accelerations; b is their reference."""
        return self._a, ctx.extras[self.key][self._idx]


class WholeBodyAllocator(QPAllocator):
    """``qp_wbc`` (see the module docstring).

    Args:
        effort_limit: |tau| per actuated joint [N, N m]; None for the model's limits.
        solver: QP backend name.
        gains: weights and gains (:class:`WholeBodyGains`).
        trunk: trunk reference (:class:`TrunkSway`) for floating-base robots.
        joint_limit_horizon: T [s] of the joint-limit acceleration bounds.
    """

    name = "qp_wbc"

    def __init__(self, effort_limit: Sequence[float] | np.ndarray | None = None,
                 solver: str = DEFAULT_SOLVER, gains: WholeBodyGains | None = None,
                 trunk: TrunkSway | None = None, joint_limit_horizon: float = 0.05,
                 feasibility_tol: float = 1e-4) -> None:
        super().__init__(effort_limit, solver, None, feasibility_tol)
        self.gains = gains or WholeBodyGains()
        self.trunk = trunk or TrunkSway()
        self.joint_limit_horizon = float(joint_limit_horizon)

    def formulation(self, robot: Robot) -> QPFormulation:
        """Blocks a, tau, f; tool/trunk/posture/effort tasks; dynamics, contacts, bounds."""
        g = self.gains
        nv, na = robot.model.nv, self.selection.shape[0]
        self.contacts = [PointContact(frame, g.friction, g.min_normal_force,
                                      g.max_normal_force, g.force_weight)
                         for frame in robot.contact_frames]
        layout = VariableLayout((("a", nv), ("tau", na), (FORCE_BLOCK, 3 * len(self.contacts))))
        for i, contact in enumerate(self.contacts):
            contact.bind(layout, i)
        base = np.arange(6) if robot.floating_base else np.zeros(0, dtype=int)
        tasks = [EndEffectorAccelerationTask(layout, robot.task_dim, key="tool_acceleration",
                                             weight=g.tool_weight, name="tool"),
                 AccelerationTargetTask(layout, robot.actuated, "a_ref", g.posture_weight,
                                        "posture"),
                 BlockTargetTask(layout, "tau", "tau_ref", g.effort_weight,
                                 name="effort_regularization")]
        if base.size:
            tasks.insert(1, AccelerationTargetTask(layout, base, "a_ref", g.trunk_weight, "trunk"))
        tasks += [c.regularization for c in self.contacts]
        equalities = [ContactDynamicsEquality(layout, self.selection, self.contacts)]
        equalities += [c.motion for c in self.contacts]
        bounds: list = [EffortBound(layout, self.limit)] + [c.normal for c in self.contacts]
        joint_limits = JointLimitAccelerationBound(layout, robot, self.joint_limit_horizon)
        if joint_limits.active:
            bounds.append(joint_limits)
        # the projection onto the tool and contact constraints is weighted like the tasks,
        # so the trunk keeps its reference and the arm does the reaching
        weight = np.ones(nv)
        weight[base] = g.trunk_weight / max(g.posture_weight, 1e-12)
        self._projection_inverse_weight = 1.0 / weight
        self._q_nominal: np.ndarray | None = None
        self._trunk0: pin.SE3 | None = None
        self._last_tau: np.ndarray | None = None
        return QPFormulation(layout, tasks, equalities=equalities,
                             inequalities=[c.friction_cone for c in self.contacts],
                             bounds=bounds)

    # -- per tick -------------------------------------------------------------------

    def prepare(self, ctx: TickContext) -> None:
        """M, h; a_des (paper mapping); the consistent references a_ref, f_ref, tau_ref."""
        kin, task, robot = ctx.kin, ctx.task, ctx.robot
        if self._q_nominal is None:
            self._q_nominal = kin.q.copy()
            if robot.floating_base:
                self._trunk0 = _pose(kin.q)
        m = ctx.mass_matrix = kin.mass_matrix()
        h = ctx.nonlinear_effects = kin.nonlinear_effects()
        cols = robot.manipulator
        j_m = task.jacobian[:, cols]
        m_mm = m[np.ix_(cols, cols)]
        minv_jt = np.linalg.solve(m_mm, np.column_stack([j_m.T, h[cols]]))
        self._inv_lambda = j_m @ minv_jt[:, :-1]
        self._drift = j_m @ minv_jt[:, -1]
        a_des = self._inv_lambda @ ctx.force - self._drift + task.bias_acceleration
        ctx.extras["tool_acceleration"] = a_des

        a_post = self._posture_acceleration(kin)
        active = [c for c in self.contacts if c.active]
        rows = [kin.jacobian(c.frame) for c in active] + [task.jacobian]
        rhs = [-kin.bias_acceleration(c.frame) for c in active] + [a_des - task.bias_acceleration]
        a_mat, b_vec = np.vstack(rows), np.concatenate(rhs)
        winv_at = self._projection_inverse_weight[:, None] * a_mat.T
        a_ref = a_post + winv_at @ np.linalg.solve(a_mat @ winv_at, b_vec - a_mat @ a_post)
        ctx.extras["a_ref"] = a_ref
        wrench = m @ a_ref + h
        f_ref = np.zeros(3 * len(self.contacts))
        jc_t = None
        if active and robot.floating_base:
            jc_t = np.column_stack([kin.jacobian(c.frame)[:, :6].T for c in active])  # 6 x 3na
            forces = np.linalg.lstsq(jc_t, wrench[:6], rcond=None)[0]
            for i, c in enumerate(active):
                f_ref[3 * c.index:3 * c.index + 3] = forces[3 * i:3 * i + 3]
        generalized = wrench.copy()
        for c in self.contacts:
            generalized -= kin.jacobian(c.frame).T @ f_ref[3 * c.index:3 * c.index + 3]
        ctx.extras["force_reference"] = f_ref
        ctx.extras["tau_ref"] = generalized[robot.actuated]

    def _posture_acceleration(self, kin) -> np.ndarray:
        """PD accelerations towards the trunk reference and the start posture (nv,)."""
        g, robot = self.gains, kin.robot
        assert self._q_nominal is not None
        dq = pin.difference(robot.model, kin.q, self._q_nominal)
        a = g.posture_kp * dq - g.posture_kd * kin.v
        if robot.floating_base:
            assert self._trunk0 is not None
            height, angles, rates, accels = self.trunk.at(kin.t)
            start = self._trunk0
            rot_ref = start.rotation @ pin.rpy.rpyToMatrix(angles[0], angles[1], 0.0)
            p_ref = start.translation + np.array([0.0, 0.0, height[0]])
            pose = _pose(kin.q)
            rot = pose.rotation
            v_lin, omega = kin.v[:3], kin.v[3:6]
            acc_world = (g.trunk_kp * (p_ref - pose.translation)
                         + g.trunk_kd * (np.array([0.0, 0.0, height[1]]) - rot @ v_lin)
                         + np.array([0.0, 0.0, height[2]]))
            omega_ref = start.rotation @ np.array([rates[0], rates[1], 0.0])
            alpha_ref = start.rotation @ np.array([accels[0], accels[1], 0.0])
            w, u = omega, v_lin  # classical -> spatial: subtract omega x v (no np.cross: slow)
            coriolis = np.array([w[1] * u[2] - w[2] * u[1], w[2] * u[0] - w[0] * u[2],
                                 w[0] * u[1] - w[1] * u[0]])
            a[:3] = rot.T @ acc_world - coriolis
            a[3:6] = (g.trunk_kp * pin.log3(rot.T @ rot_ref)
                      + g.trunk_kd * (rot.T @ omega_ref - omega) + rot.T @ alpha_ref)
        return a

    # -- results ----------------------------------------------------------------------

    def applied_force(self, kin: TaskKinematics, generalized: np.ndarray,
                      result: SolveResult | None, fallback: bool) -> np.ndarray:
        """The F whose paper mapping gives the tool acceleration the solution commits to."""
        if fallback or result is None:
            a = self._ctx.extras.get("a_ref")
        else:
            a = result.x[self._form.layout.slice("a")] if self._form else None
            self._last_tau = self.efforts(result.x).copy()
        if a is None or not np.isfinite(a).all() or not hasattr(self, "_inv_lambda"):
            return np.zeros(kin.jacobian.shape[0])
        return np.linalg.solve(self._inv_lambda, kin.jacobian @ a + self._drift)

    def _fallback(self, ctx: TickContext, reason: str,
                  result: SolveResult | None) -> AllocationResult:
        """The consistent reference tau_ref (clipped), else the last good efforts."""
        self.failures += 1
        logger.warning("qp_wbc (%s): QP failed (%s); applying the reference efforts",
                       self.solver.name, reason)
        tau = ctx.extras.get("tau_ref")
        if tau is None or not np.isfinite(tau).all():
            tau = self._last_tau if self._last_tau is not None else np.zeros(self.limit.shape)
        tau = np.clip(tau, -self.limit, self.limit)
        return self._result(ctx.task, tau, result, fallback=True, status=reason)


def _pose(q: np.ndarray) -> pin.SE3:
    """World pose of a free-flyer root from q[:7] (xyz, quaternion xyzw)."""
    return pin.XYZQUATToSE3(q[:7])

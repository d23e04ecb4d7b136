"""``qp_wbc``: the whole-body QP with contacts that realizes the L1-augmented tool command.

Decision x = [a (nv); f (3 nc)], forces world frame [N]; the efforts are the actuated rows
of the equations of motion, tau(x) = S (M a + h - sum_c J_c^T f_c)
(:class:`~wbc.qp.wholebody_terms.EquationsOfMotion`). Problem::

    min   w_tool ||J a + Jdot v - a_des||^2 + w_trunk ||a_base - a_ref,base||^2
          + w_post ||a_joints - a_ref,joints||^2 + sum_c w_f ||f_c - f_ref,c||^2
          + w_tau ||tau(x) - tau_ref||^2
    s.t.  unactuated rows of M(q) a + h(q, v) = sum_c J_c^T f_c   (the free flyer's 6)
          J_c a + Jdot_c v = 0              for every stance foot c
          |f_x|, |f_y| <= mu/sqrt(2) f_z,   f_min <= f_z <= f_max  (swing feet: f = 0)
          -limit <= tau(x) <= limit,        joint limits as acceleration bounds

with the controller's model (its expected object mass). It is the QP on
[a; tau; f] with the full dynamics as equality, with tau eliminated: the same optimum on a
third fewer variables and half the equality rows (the solve costs about two thirds). The
contacts are :class:`~wbc.qp.contacts.PointContact` objects; every term has fixed
dimensions.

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
force reference is the least-norm split of the trunk's wrench over the stance feet, and
tau_ref = tau(a_ref, f_ref). So x_ref = (a_ref, f_ref) zeroes every task (tau_ref's
included) and meets every equality: with no bound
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
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from robots.kinematics import TaskKinematics
from robots.linalg import least_squares, spd_solve
from robots.robot import Robot
from wbc.allocation import AllocationResult
from wbc.qp.allocators import QPAllocator
from wbc.qp.contacts import FORCE_BLOCK, PointContact
from wbc.qp.force_plan import ForcePlanner
from wbc.qp.formulation import QPFormulation
from wbc.qp.problem import TickContext, VariableLayout
from wbc.qp.solvers import DEFAULT_SOLVER, SolveResult
from wbc.qp.stepping import GaitPlan, Stepper
from wbc.qp.terms import EndEffectorAccelerationTask, JointLimitAccelerationBound
from wbc.qp.trunk_loop import TrunkL1, TrunkLoopGains
from wbc.qp.wholebody_terms import (
    AccelerationTargetTask,
    EffortLimitInequality,
    EffortTargetTask,
    EquationsOfMotion,
    SwingFootTask,
    TrunkSway,
    UnactuatedDynamicsEquality,
    WholeBodyGains,
)
from wbc.task_space import Reference

logger = logging.getLogger(__name__)

LEG_PROJECTION_WEIGHT = 1e-2
"""Weight of a leg joint's posture target in the projection (arm joints: 1, trunk rows:
trunk_weight / posture_weight)."""


class WholeBodyAllocator(QPAllocator):
    """``qp_wbc`` (see the module docstring).

    Args:
        effort_limit: |tau| per actuated joint [N, N m]; None for the model's limits.
        solver: QP backend name.
        gains: weights and gains (:class:`WholeBodyGains`).
        trunk: trunk reference (:class:`TrunkSway`) for floating-base robots.
        gait: how the feet step (:class:`~wbc.qp.stepping.GaitPlan`; None or ``"stand"``
            keeps every foot down).
        trunk_loop: the trunk task's L1 loop (:class:`~wbc.qp.trunk_loop.TrunkLoopGains`
            with ``adaptive`` true), or None for the trunk PD.
        control_period: dt [s] (the trunk loop's discretization).
        joint_limit_horizon: T [s] of the joint-limit acceleration bounds.
    """

    name = "qp_wbc"

    def __init__(self, effort_limit: Sequence[float] | np.ndarray | None = None,
                 solver: str = DEFAULT_SOLVER, gains: WholeBodyGains | None = None,
                 trunk: TrunkSway | None = None, gait: GaitPlan | None = None,
                 trunk_loop: TrunkLoopGains | None = None, control_period: float = 1e-3,
                 joint_limit_horizon: float = 0.05, feasibility_tol: float = 1e-4) -> None:
        super().__init__(effort_limit, solver, None, feasibility_tol)
        self.gains = gains or WholeBodyGains()
        self.trunk = trunk or TrunkSway()
        self.gait = gait if gait is not None and gait.walking else None
        self.trunk_loop = trunk_loop if trunk_loop is not None and trunk_loop.adaptive else None
        self.control_period = float(control_period)
        self.trunk_l1: TrunkL1 | None = None
        """The trunk task's L1 loop of the current run (built at its first tick)."""
        self.joint_limit_horizon = float(joint_limit_horizon)

    def formulation(self, robot: Robot) -> QPFormulation:
        """Blocks a, f; tool/trunk/posture/effort tasks; dynamics, contacts, limits."""
        g = self.gains
        nv = robot.model.nv
        if not np.array_equal(self.selection, np.eye(nv)[robot.actuated]):
            raise ValueError("qp_wbc takes the robot's own actuation (S picks the actuated "
                             "joints): its efforts are rows of the equations of motion")
        planned = self.gait is not None and self.gait.mpc.enabled and robot.floating_base
        force_weight = self.gait.mpc.tracking_weight if planned else g.force_weight
        self.contacts = [PointContact(frame, g.friction, g.min_normal_force,
                                      g.max_normal_force, force_weight)
                         for frame in robot.contact_frames]
        layout = VariableLayout((("a", nv), (FORCE_BLOCK, 3 * len(self.contacts))))
        for i, contact in enumerate(self.contacts):
            contact.bind(layout, i)
        self.dynamics = EquationsOfMotion(layout, robot.actuated, self.contacts)
        base = np.arange(6) if robot.floating_base else np.zeros(0, dtype=int)
        tasks = [EndEffectorAccelerationTask(layout, robot.task_dim, key="tool_acceleration",
                                             weight=g.tool_weight, name="tool"),
                 AccelerationTargetTask(layout, robot.actuated, "a_ref", g.posture_weight,
                                        "posture"),
                 EffortTargetTask(self.dynamics, "tau_ref", g.effort_weight)]
        if base.size:
            tasks.insert(1, AccelerationTargetTask(layout, base, "a_ref", g.trunk_weight, "trunk"))
        tasks += [c.regularization for c in self.contacts]
        self.stepper = None
        if self.gait is not None and self.contacts:
            self.stepper = Stepper(self.gait, tuple(robot.contact_frames))
            tasks += [SwingFootTask(layout, c, g.swing_weight) for c in self.contacts]
        self.force_planner = (ForcePlanner(self.gait.mpc, robot.model, self.contacts,
                                           self.stepper)
                              if planned and self.stepper is not None else None)
        equalities = [UnactuatedDynamicsEquality(self.dynamics)]
        equalities += [c.motion for c in self.contacts]
        bounds: list = [c.normal for c in self.contacts]
        joint_limits = JointLimitAccelerationBound(layout, robot, self.joint_limit_horizon)
        if joint_limits.active:
            bounds.append(joint_limits)
        # the projection onto the tool and contact constraints is weighted like the tasks,
        # so the trunk keeps its reference and the arm does the reaching; a leg's joints
        # follow from its foot and the trunk (3 joints, 3 foot coordinates), so their
        # posture targets get a hundredth of the weight: they never pull the trunk
        weight = np.ones(nv)
        weight[base] = g.trunk_weight / max(g.posture_weight, 1e-12)
        if robot.floating_base:
            legs = np.setdiff1d(robot.actuated, robot.manipulator)
            weight[legs] = LEG_PROJECTION_WEIGHT
        self._projection_inverse_weight = 1.0 / weight
        self._q_nominal: np.ndarray | None = None
        self._trunk0: pin.SE3 | None = None
        self._trunk0_rpy = np.zeros(3)
        self._trunk_now: pin.SE3 | None = None  # the measured trunk pose of this tick
        self.trunk_l1 = None
        self._last_tau: np.ndarray | None = None
        inequalities = [EffortLimitInequality(self.dynamics, self.limit)]
        inequalities += [c.friction_cone for c in self.contacts]
        return QPFormulation(layout, tasks, equalities=equalities, inequalities=inequalities,
                             bounds=bounds)

    def efforts(self, x: np.ndarray) -> np.ndarray:
        """tau = S (M a + h - J_c^T f) at this tick for the decision x = [a; f] (na,)."""
        return self.dynamics.efforts(x)

    # -- per tick -------------------------------------------------------------------

    def prepare(self, ctx: TickContext) -> None:
        """M, h; a_des (paper mapping); the consistent references a_ref, f_ref, tau_ref."""
        kin, task, robot = ctx.kin, ctx.task, ctx.robot
        m = ctx.mass_matrix = kin.mass_matrix()
        if self._q_nominal is None:
            self._q_nominal = kin.q.copy()
            if robot.floating_base:
                self._trunk0 = _pose(kin.q)
                self._trunk0_rpy = pin.rpy.matrixToRpy(self._trunk0.rotation)
                if self.trunk_loop is not None:  # composite inertias along z, roll, pitch
                    g = self.gains
                    self.trunk_l1 = TrunkL1(np.diag(m)[2:5], g.trunk_kp, g.trunk_kd,
                                            self.trunk_loop, self.control_period)
        self._trunk_now = _pose(kin.q) if robot.floating_base else None
        h = ctx.nonlinear_effects = kin.nonlinear_effects()
        cols = robot.manipulator_rows
        j_m = task.jacobian[:, cols]
        m_mm = m[cols, cols] if isinstance(cols, slice) else m[np.ix_(cols, cols)]
        minv_jt = spd_solve(m_mm, np.column_stack([j_m.T, h[cols]]))
        self._inv_lambda = j_m.dot(minv_jt[:, :-1])
        self._drift = j_m.dot(minv_jt[:, -1])
        a_des = self._inv_lambda.dot(ctx.force) - self._drift + task.bias_acceleration
        ctx.extras["tool_acceleration"] = a_des

        swing = self._step(ctx)
        a_post = self._posture_acceleration(kin)
        active = [c for c in self.contacts if c.active]
        swinging = [c for c in self.contacts if c.index in swing]
        rows = ([kin.jacobian(c.frame) for c in active + swinging] + [task.jacobian])
        rhs = ([-kin.bias_acceleration(c.frame) for c in active]
               + [swing[c.index] - kin.bias_acceleration(c.frame) for c in swinging]
               + [a_des - task.bias_acceleration])
        a_mat, b_vec = np.vstack(rows), np.concatenate(rhs)
        winv_at = self._projection_inverse_weight[:, None] * a_mat.T
        a_ref = a_post + winv_at.dot(spd_solve(a_mat.dot(winv_at), b_vec - a_mat.dot(a_post)))
        ctx.extras["a_ref"] = a_ref
        dynamics = self.dynamics
        dynamics.update(ctx)  # M, h and the contact Jacobians of this tick
        f_ref = None
        if self.force_planner is not None:  # the MPC's forces of this step
            wrench = None
            if self.trunk_l1 is not None:  # the loop's command, as a wrench on the body
                u = self.trunk_l1.wrench
                wrench = -np.array([0.0, 0.0, u[0], u[1], u[2], 0.0])
            f_ref = self.force_planner.forces(kin, kin.t, self._trunk_reference, wrench)
        if f_ref is None:
            f_ref = self._least_norm_forces(m, h, a_ref, active)
        ctx.extras["force_reference"] = f_ref
        # tau_ref: the actuated rows of the dynamics at (a_ref, f_ref)
        ctx.extras["tau_ref"] = dynamics.efforts(np.concatenate([a_ref, f_ref]))

    def _least_norm_forces(self, m: np.ndarray, h: np.ndarray, a_ref: np.ndarray,
                           active: list[PointContact]) -> np.ndarray:
        """The least-norm stance forces that carry the trunk rows of M a_ref + h (3 nc,).

        The trunk rows of the equations of motion already hold -J_c,base^T of every foot
        (:class:`EquationsOfMotion`, updated for this tick); a swing foot's columns are
        zeroed, which leaves its forces at zero in the least-norm solution."""
        dynamics = self.dynamics
        if not active or not self.robot.floating_base:
            return np.zeros(dynamics.force_columns.stop - dynamics.force_columns.start)
        wrench = m[:6].dot(a_ref) + h[:6]
        carried = dynamics.matrix[:6, dynamics.force_columns]  # -J_c,base^T
        if len(active) < len(self.contacts):
            carried = carried * np.repeat([c.active for c in self.contacts], 3)
        return -least_squares(carried, wrench)

    def _trunk_path(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                             np.ndarray, np.ndarray]:
        """The trunk reference at time t: the sway's (height, angles, rates, accels)
        (:meth:`TrunkSway.at`) and the trunk's position [m] and velocity [m/s] (world),
        its start plus the gait's drift along x and the sway's height."""
        assert self._trunk0 is not None
        height, angles, rates, accels = self.trunk.at(t)
        drift, drift_rate = (self.stepper.trunk_drift(t) if self.stepper is not None
                             else (0.0, 0.0))
        position = self._trunk0.translation + np.array([drift, 0.0, height[0]])
        return height, angles, rates, accels, position, np.array([drift_rate, 0.0, height[1]])

    def _trunk_reference(self, t: float
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The trunk reference at time t for the force planner: (roll, pitch, yaw) [rad],
        their rates [rad/s], position [m] and velocity [m/s], world frame."""
        _, angles, rates, _, position, velocity = self._trunk_path(t)
        rpy = self._trunk0_rpy + np.array([angles[0], angles[1], 0.0])
        return rpy, np.array([rates[0], rates[1], 0.0]), position, velocity

    def _step(self, ctx: TickContext) -> dict[int, np.ndarray]:
        """Switch the contacts to the gait's stance; the swing feet's desired accelerations
        (also left in ``ctx.extras["swing_acceleration"]``)."""
        if self.stepper is None:
            return {}
        kin = ctx.kin
        rot = self._trunk_now.rotation
        stance, swing = self.stepper.update(kin, kin.t, kin.q[:2], (rot @ kin.v[:3])[:2])
        for contact, down in zip(self.contacts, stance, strict=True):
            contact.active = bool(down)
        ctx.extras["swing_acceleration"] = swing
        return swing

    def _posture_acceleration(self, kin) -> np.ndarray:
        """PD accelerations towards the trunk reference and the start posture (nv,)."""
        g, robot = self.gains, kin.robot
        assert self._q_nominal is not None
        dq = pin.difference(robot.model, kin.q, self._q_nominal)
        a = g.posture_kp * dq - g.posture_kd * kin.v
        if robot.floating_base:
            assert self._trunk0 is not None
            height, angles, rates, accels, p_ref, v_ref = self._trunk_path(kin.t)
            start = self._trunk0
            still = self.trunk.still  # the start pose: no rotation, rate or acceleration
            rot_ref = (start.rotation if still
                       else start.rotation @ pin.rpy.rpyToMatrix(angles[0], angles[1], 0.0))
            pose = self._trunk_now
            rot = pose.rotation
            v_lin, omega = kin.v[:3], kin.v[3:6]
            acc_world = (g.trunk_kp * (p_ref - pose.translation)
                         + g.trunk_kd * (v_ref - rot @ v_lin)
                         + np.array([0.0, 0.0, height[2]]))
            omega_ref = _ZERO3 if still else start.rotation @ np.array([rates[0], rates[1], 0.0])
            alpha_ref = _ZERO3 if still else start.rotation @ np.array([accels[0], accels[1], 0.0])
            w, u = omega, v_lin  # classical -> spatial: subtract omega x v (no np.cross: slow)
            coriolis = np.array([w[1] * u[2] - w[2] * u[1], w[2] * u[0] - w[0] * u[2],
                                 w[0] * u[1] - w[1] * u[0]])
            if self.trunk_l1 is not None:  # height, roll and pitch from the L1 loop
                loop = self._trunk_loop_acceleration(pose, kin.v, start, height, angles, rates)
                acc_world[2] = loop[0] + height[2]
            a[:3] = rot.T @ acc_world - coriolis
            a[3:6] = (g.trunk_kp * pin.log3(rot.T @ rot_ref)
                      + g.trunk_kd * (rot.T @ omega_ref - omega) + rot.T @ alpha_ref)
            if self.trunk_l1 is not None:
                a[3:5] = loop[1:] + (rot.T @ alpha_ref)[:2]
        return a

    def _trunk_loop_acceleration(self, pose: pin.SE3, v: np.ndarray, start: pin.SE3,
                                 height: np.ndarray, angles: np.ndarray,
                                 rates: np.ndarray) -> np.ndarray:
        """The L1 loop's accelerations (z, roll, pitch) at the measured trunk state."""
        assert self.trunk_l1 is not None
        state = _trunk_state(pose, v)
        start_rpy = self._trunk0_rpy
        reference = Reference(
            np.array([start.translation[2] + height[0], start_rpy[0] + angles[0],
                      start_rpy[1] + angles[1]]),
            np.array([height[1], rates[0], rates[1]]))
        return self.trunk_l1.acceleration(state, reference)

    # -- results ----------------------------------------------------------------------

    def applied_force(self, kin: TaskKinematics, generalized: np.ndarray,
                      result: SolveResult | None, fallback: bool) -> np.ndarray:
        """The F whose paper mapping gives the tool acceleration the solution commits to."""
        if fallback or result is None:
            a = self._ctx.extras.get("a_ref")
        else:
            a = result.x[self._form.layout.slice("a")] if self._form else None
            self._last_tau = self.efforts(result.x).copy()
        if self.trunk_l1 is not None and a is not None and np.isfinite(a).all():
            trunk = self._trunk_now if not fallback else _pose(self._ctx.kin.q)  # this tick's
            self.trunk_l1.observe(_trunk_acceleration(trunk.rotation, self._ctx.kin.v, a))
        if a is None or not np.isfinite(a).all() or not hasattr(self, "_inv_lambda"):
            return np.zeros(kin.jacobian.shape[0])
        return spd_solve(self._inv_lambda, kin.jacobian.dot(a) + self._drift)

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


_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


def _trunk_state(pose: pin.SE3, v: np.ndarray) -> np.ndarray:
    """[z, zdot, roll, roll rate, pitch, pitch rate] of a free-flyer trunk: world height and
    vertical speed [m, m/s], roll and pitch [rad] and the world angular velocity about x and
    y [rad/s] (the roll and pitch rates for small tilts)."""
    rot = pose.rotation
    velocity, omega = rot @ v[:3], rot @ v[3:6]
    rpy = pin.rpy.matrixToRpy(rot)
    return np.array([pose.translation[2], velocity[2], rpy[0], omega[0], rpy[1], omega[1]])


def _trunk_acceleration(rot: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(z, roll, pitch) accelerations of the trunk (world_R_base ``rot``) for generalized
    accelerations ``a``:
    the world vertical (classical) acceleration [m/s^2] and the base-frame angular
    accelerations about x and y [rad/s^2]."""
    omega, lin = v[3:6], v[:3]
    classical = a[:3] + np.array([omega[1] * lin[2] - omega[2] * lin[1],
                                  omega[2] * lin[0] - omega[0] * lin[2],
                                  omega[0] * lin[1] - omega[1] * lin[0]])
    return np.array([(rot @ classical)[2], a[3], a[4]])


def _pose(q: np.ndarray) -> pin.SE3:
    """World pose of a free-flyer root from q[:7] (xyz, quaternion xyzw)."""
    return pin.XYZQUATToSE3(q[:7])

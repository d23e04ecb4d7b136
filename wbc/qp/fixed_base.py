"""The fixed-base QP allocators: ``qp_force`` (the efforts closest to the paper's J^T F in
the task force they realize) and ``qp_dynamics`` (joint accelerations and efforts under
the equations of motion). Both return the paper's command when no limit binds, and on a
redundant arm both add the efforts of a posture held in the task's null space
(:class:`~wbc.null_space.NullSpacePosture`), which change no task acceleration; the
force they report to the L1 layer is then the dynamically consistent one.

``qp_force`` takes the exact shortcut first (the unconstrained optimum, one symmetric
solve, is the optimum whenever it lies inside the effort box: every tick on which no limit
binds) and runs compiled where the extension is active
(:class:`~wbc.qp.realized_force.CompiledRealizedForce`: the same numbers in one call).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np

from robots.extension import extension
from robots.kinematics import Kinematics, TaskKinematics
from robots.robot import Robot
from wbc.allocation import AllocationResult
from wbc.null_space import NullSpacePosture, PostureGains
from wbc.qp.allocators import QPAllocator
from wbc.qp.formulation import QPFormulation
from wbc.qp.problem import TickContext, VariableLayout
from wbc.qp.realized_force import CompiledRealizedForce, RealizedForceQP
from wbc.qp.shortcuts import PATHS
from wbc.qp.solvers import DEFAULT_SOLVER, ProxsuiteSolver, SolveResult
from wbc.qp.terms import (
    BlockTargetTask,
    DynamicsEquality,
    EffortBound,
    EndEffectorAccelerationTask,
    JointLimitAccelerationBound,
)

logger = logging.getLogger(__name__)

class _NullSpacePostureAllocator(QPAllocator):
    """A QP allocator that holds a redundant arm's null space (see the module docstring)."""

    posture: NullSpacePosture

    def null_space_efforts(self, ctx: TickContext) -> np.ndarray | None:
        """S tau_null of this tick (na,) on a redundant arm, else None."""
        if not self.posture.active:
            return None
        null = self.posture.torque(ctx.kin)
        return null if self._full_actuation else self.selection.dot(null)

    def applied_force(self, kin: TaskKinematics, generalized: np.ndarray,
                      result: SolveResult | None, fallback: bool) -> np.ndarray:
        """On a redundant arm the dynamically consistent task force of the efforts
        (:meth:`~wbc.null_space.NullSpacePosture.task_force`), else the least-squares one."""
        if self.posture.active and np.isfinite(kin.jacobian).all():
            return self.posture.task_force(self._ctx.kin, generalized)
        return super().applied_force(kin, generalized, result, fallback)


class QPForceAllocator(_NullSpacePostureAllocator):
    """``qp_force``: the closest achievable J^T F to the commanded F under effort limits.

    Decision: actuated efforts tau (na). Problem::

        min_tau  ||P S^T tau - P J^T F||^2 + r ||tau - S J^T F||^2
        s.t.     -limit <= tau <= limit            (native box)

    with P = (J J^T)^-1 J, so ``P S^T tau`` is the task force [N] the efforts realize
    (the least-squares ``force_from_efforts``) and ``P J^T F = F`` for a full-row-rank J.
    Why this form: the error is measured where the command lives, in task space
    (per-axis weights ``force_weight`` [1/N^2]), whereas ``min ||tau - J^T F||^2`` (the
    other candidate) is separable in the box and gives back plain clipping. The small
    regularization r (``regularization``, default 1e-4) makes H positive definite and
    fixes the null-space efforts of redundant robots. With no bound active both terms
    vanish at tau = S J^T F, so the QP returns the paper's J^T F (to solver tolerance).

    "Closest" is Euclidean and not direction-preserving: when the arm torque saturates,
    the QP may add a sideways force that frees arm torque for the saturated axis. At
    theta = 30 deg, F = (0, 100) N and an 8 N m arm limit, clipping realizes (0, 30.8) N
    (error 69 N), qp_force (30.0, 48.1) N (error 60 N). Weight the axes to change that.
    """

    name = "qp_force"
    shortcuts = True
    """With no limit binding, the unconstrained optimum (one symmetric solve) is the QP's
    optimum and ProxSuite is not called (``info["path"]`` ``"equality"``; set False to
    solve every tick with the backend)."""
    compiled = True
    """Run each tick compiled where the extension is active and the backend is ProxSuite
    (False: the Python reference, :meth:`QPAllocator.allocate`)."""

    def __init__(self, effort_limit: Sequence[float] | np.ndarray | None = None,
                 solver: str = DEFAULT_SOLVER, selection: np.ndarray | None = None,
                 regularization: float = 1e-4, force_weight: float | np.ndarray = 1.0,
                 feasibility_tol: float = 1e-4, posture: PostureGains | None = None) -> None:
        super().__init__(effort_limit, solver, selection, feasibility_tol)
        self.regularization = float(regularization)
        self.force_weight = force_weight
        self.posture = NullSpacePosture(posture)
        self.native: CompiledRealizedForce | None = None
        """The compiled tick of this run, or None: the Python reference runs (:attr:`compiled`
        is off, the extension is absent or ``L1WBC_TICK=python``, the backend is not
        ProxSuite, or a subclass may have changed the problem)."""

    def reset(self, robot: Robot) -> None:
        """As :meth:`QPAllocator.reset`, then the compiled tick where it can run."""
        super().reset(robot)
        usable = (self.compiled and type(self) is QPForceAllocator
                  and isinstance(self.solver, ProxsuiteSolver) and extension() is not None)
        if self.compiled and type(self) is not QPForceAllocator and extension() is not None:
            logger.info("%s is a subclass of qp_force: its ticks run the Python path",
                        type(self).__name__)
        self.native = CompiledRealizedForce(
            self.selection, self._full_actuation, self.limit, self._saturation_level,
            self.regularization, self.force_weight, robot.task_dim, self.feasibility_tol,
            self.solver) if usable else None

    def allocate(self, force: np.ndarray, kin: Kinematics) -> AllocationResult:
        """The compiled tick when it is active for this backend, else the Python one (the
        reference: :meth:`QPAllocator.allocate`); both give the same efforts."""
        compiled = self.native
        if compiled is None or compiled.solver is not self.solver:
            return super().allocate(force, kin)
        ctx = self._ctx
        ctx.kin, ctx.force = kin, np.asarray(force, float)
        null = p_map = None
        if self.posture.active:  # its terms need a finite state (the posture keeps q_0)
            q, v, f = kin.q, kin.v, ctx.force
            if not math.isfinite(f.dot(f) + q.dot(q) + v.dot(v)
                                 + np.add.reduce(kin.task.jacobian, axis=None)):
                return super().allocate(force, kin)  # the Python tick's safe command
            try:
                p_map = self.posture.force_map(kin)
                null = self.posture.torque(kin)
            except Exception:  # (as the Python tick treats a term that raises)
                return super().allocate(force, kin)
            if not self._full_actuation:
                null = self.selection.dot(null)
        (x, tau, applied, success, status, iterations, prepare_s, build_s, solve_s,
         objective, path, saturated) = compiled.solve(
            kin.task.jacobian, ctx.force, kin.q, kin.v, null, p_map, self.shortcuts)
        self._path = PATHS[path] if path < len(PATHS) else "none"
        result = SolveResult(x, success, status, iterations, solve_s, objective)
        self.last_solution = result if iterations >= 0 else None
        if not success:
            self._phase = (prepare_s, build_s)
            return self._fallback(ctx, status, self.last_solution)
        info = {"status": status, "iterations": iterations, "solve_time_s": solve_s,
                "objective": objective, "fallback": False, "solver": self.solver.name,
                "prepare_time_s": prepare_s, "build_time_s": build_s, "path": self._path}
        return AllocationResult(tau=tau, applied_force=applied, saturated=saturated, info=info)

    def formulation(self, robot: Robot) -> RealizedForceQP:
        """The realized-force task, the regularization to S J^T F and the effort box,
        assembled by :class:`~wbc.qp.realized_force.RealizedForceQP` (with the
        dynamically consistent force map on a redundant arm)."""
        self.posture.reset(robot)
        return RealizedForceQP(self.selection, self.limit, self.regularization,
                               self.force_weight, robot.task_dim,
                               self.posture.force_map if self.posture.active else None)

    def prepare(self, ctx: TickContext) -> None:
        """tau_jt = S J^T F, the paper's efforts (+ the null-space posture's)."""
        tau_jt = self._form.efforts_for(ctx)
        null = self.null_space_efforts(ctx)
        ctx.extras["tau_jt"] = tau_jt if null is None else tau_jt + null


class QPDynamicsAllocator(_NullSpacePostureAllocator):
    """``qp_dynamics``: the dynamics-consistent QP on joint accelerations and efforts.

    Decision x = [a (nv); tau (na)]. Problem::

        min   w_ee ||J a + Jdot v - a_des||^2 + w_a ||a - a_jt||^2 + w_tau ||tau - tau_jt||^2
        s.t.  M(q) a + h(q, v) = S^T tau                      (controller's model)
              -limit <= tau <= limit                           (box)
              a_min(q, v) <= a <= a_max(q, v)                  (finite joint limits only)

    How the force command becomes the target. F (from the L1 / PD law) already contains
    the gravity-compensating part (learned by the adaptation, or the PD's steady offset),
    so it must not be combined with the model's gravity a second time. The target is the
    end-effector acceleration the controller's model predicts under the paper's mapping::

        tau_jt = S J^T F,   a_jt = M^-1 (S^T tau_jt - h),   a_des = J a_jt + Jdot v

    (M, h from the controller's Pinocchio model, with the expected object mass m_hat).
    Identity (tested): with no bound active, x = (a_jt, tau_jt) zeroes every task and
    satisfies the equality, so the QP returns tau = S J^T F exactly -- the paper's
    command -- and, when M, h are the plant's, the plant's EE acceleration under that
    tau is a_des. For a square J with full actuation (the paper's robot) tau = J^T F holds
    for ANY nominal model: M and h cancel. They matter only when limits bind: then the
    QP trades off in the model's acceleration metric (EE acceleration first, weight
    ``task_weight``; ``posture_weight`` keeps the joint accelerations of redundant robots
    near a_jt; ``effort_weight`` makes H positive definite).

    Args:
        joint_limit_horizon: T [s] of :class:`~wbc.qp.terms.JointLimitAccelerationBound`,
            used when the model has finite position limits.
    """

    name = "qp_dynamics"

    def __init__(self, effort_limit: Sequence[float] | np.ndarray | None = None,
                 solver: str = DEFAULT_SOLVER, selection: np.ndarray | None = None,
                 task_weight: float = 1.0, posture_weight: float = 1e-3,
                 effort_weight: float = 1e-6, joint_limit_horizon: float = 0.05,
                 feasibility_tol: float = 1e-4, posture: PostureGains | None = None) -> None:
        super().__init__(effort_limit, solver, selection, feasibility_tol)
        self.task_weight, self.posture_weight = float(task_weight), float(posture_weight)
        self.effort_weight = float(effort_weight)
        self.joint_limit_horizon = float(joint_limit_horizon)
        self.posture = NullSpacePosture(posture)

    def formulation(self, robot: Robot) -> QPFormulation:
        """Blocks a, tau; EE-acceleration, posture and effort tasks; dynamics; bounds."""
        self.posture.reset(robot)
        layout = VariableLayout((("a", robot.model.nv), ("tau", self.selection.shape[0])))
        tasks = [
            EndEffectorAccelerationTask(layout, robot.task_dim, weight=self.task_weight),
            BlockTargetTask(layout, "a", "a_jt", self.posture_weight, name="posture"),
            BlockTargetTask(layout, "tau", "tau_jt", self.effort_weight,
                            name="effort_regularization"),
        ]
        bounds: list = [EffortBound(layout, self.limit)]
        joint_limits = JointLimitAccelerationBound(layout, robot, self.joint_limit_horizon)
        if joint_limits.active:
            bounds.append(joint_limits)
        return QPFormulation(layout, tasks, equalities=[DynamicsEquality(layout, self.selection)],
                             bounds=bounds)

    def prepare(self, ctx: TickContext) -> None:
        """M, h of the controller's model; tau_jt, a_jt and a_des (see class docstring)."""
        ctx.mass_matrix = ctx.kin.mass_matrix()
        ctx.nonlinear_effects = ctx.kin.nonlinear_effects()
        tau_jt = self.selection @ (ctx.task.jacobian.T @ ctx.force)
        null = self.null_space_efforts(ctx)  # (no task acceleration: a_des is unchanged)
        if null is not None:
            tau_jt = tau_jt + null
        a_jt = np.linalg.solve(ctx.mass_matrix, self.selection.T @ tau_jt
                               - ctx.nonlinear_effects)
        ctx.extras["tau_jt"] = tau_jt
        ctx.extras["a_jt"] = a_jt
        ctx.extras["ee_acceleration_target"] = (ctx.task.jacobian @ a_jt
                                                + ctx.task.bias_acceleration)

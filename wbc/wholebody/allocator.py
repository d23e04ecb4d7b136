"""``qp_wbc``: the whole-body QP with contacts that realizes the L1-augmented tool command.

Decision x = [a (nv); f (3 nc)], forces world frame [N]; the efforts are the actuated rows
of the equations of motion, tau(x) = S (M a + h - sum_c J_c^T f_c)
(:class:`~wbc.wholebody.terms.EquationsOfMotion`). Problem::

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
formulation is a :class:`~wbc.wholebody.formulation.WholeBodyFormulation`: its contacts
are :class:`~wbc.wholebody.contacts.PointContact` objects, its tasks are added by name
(``tool``, ``trunk``, ``posture``, ``effort``, one ``swing[foot]`` per foot when walking),
and a user adds more with :meth:`WholeBodyAllocator.add_task` and
:meth:`WholeBodyAllocator.add_contact`. Every term has fixed dimensions.

**The tick.** state -> kinematics -> tool L1 -> legged plan
(:class:`~wbc.legged.plan.LeggedController`: stance, swing targets, the trunk's
acceleration, the planned forces) -> this QP -> efforts. The QP knows nothing of gaits: it
switches its contacts to the plan's stance and writes the plan's targets into its tasks.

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
from typing import Any

import numpy as np
import pinocchio as pin

from robots.kinematics import TaskKinematics
from robots.robot import Robot, index_rows
from robots.terrain import Ground
from wbc.allocation import AllocationResult
from wbc.failures import LATER_FAILURES, failure_level
from wbc.legged.gait_plan import GaitPlan
from wbc.legged.mpc_worker import WorkerError
from wbc.legged.plan import ForceCone, LeggedController, LeggedPlan
from wbc.legged.trunk import TrunkSway
from wbc.legged.trunk_loop import TrunkL1, TrunkLoopGains
from wbc.qp.allocators import QPAllocator
from wbc.qp.problem import DenseQP, TickContext
from wbc.qp.solvers import DEFAULT_SOLVER, ProxsuiteSolver, SolveResult
from wbc.wholebody.arrays import Reference, TickArrays, TickSolution, TickStructure, ToolMapping
from wbc.wholebody.builtin import add_builtin_terms, projection_inverse_weight
from wbc.wholebody.compiled_allocate import CompiledAllocate, SettledAttribute
from wbc.wholebody.contacts import Contact, to_contact_axes
from wbc.wholebody.formulation import WholeBodyFormulation
from wbc.wholebody.terms import WholeBodyGains
from wbc.wholebody.tick import consistent_reference, efforts, tool_acceleration
from wbc.wholebody.tick_solver import TickSolver

logger = logging.getLogger(__name__)

class WholeBodyAllocator(QPAllocator):
    """``qp_wbc`` (see the module docstring).

    Args:
        effort_limit: |tau| per actuated joint [N, N m]; None for the model's limits.
        solver: QP backend name.
        gains: weights and gains (:class:`WholeBodyGains`).
        trunk: trunk reference (:class:`~wbc.legged.trunk.TrunkSway`) for floating-base
            robots.
        gait: how the feet step (:class:`~wbc.legged.stepping.GaitPlan`; None or
            ``"stand"`` keeps every foot down).
        trunk_loop: the trunk task's L1 loop (:class:`~wbc.legged.trunk_loop.TrunkLoopGains`
            with ``adaptive`` true), or None for the trunk PD.
        control_period: dt [s] (the trunk loop's discretization).
        joint_limit_horizon: T [s] of the joint-limit acceleration bounds.
        ground: the ground the feet stand on (:class:`robots.terrain.Ground`; None: flat).
    """

    name = "qp_wbc"
    shortcuts = True
    lean = True
    """Solve each tick from its arrays (:mod:`wbc.wholebody.tick`) when the run has only
    the built-in tasks and contacts; False assembles every tick from the formulation's
    terms (the same QP: a test compares the two tick by tick)."""
    compiled = True
    """On the lean path, solve each tick with the compiled tick (:mod:`wbc.wholebody.native`)
    where it is active; False keeps the numpy reference (the same numbers: tested)."""
    fused = True
    """On the compiled path, take each tick (but the run's first) in one compiled call
    (:mod:`wbc.wholebody.compiled_allocate`) where the run qualifies; False keeps the layered
    calls (the same numbers: tested)."""

    # the latest tick's objects; after a compiled call, built when first read
    tick_arrays = SettledAttribute()
    last_tick = SettledAttribute()
    plan = SettledAttribute()
    last_solution = SettledAttribute()
    _reference = SettledAttribute()
    _tool = SettledAttribute()
    _ctx = SettledAttribute()

    def __init__(self, effort_limit: Sequence[float] | np.ndarray | None = None,
                 solver: str = DEFAULT_SOLVER, gains: WholeBodyGains | None = None,
                 trunk: TrunkSway | None = None, gait: GaitPlan | None = None,
                 trunk_loop: TrunkLoopGains | None = None, control_period: float = 1e-3,
                 joint_limit_horizon: float = 0.05, feasibility_tol: float = 1e-4,
                 ground: Ground | None = None) -> None:
        self._pending_step: CompiledAllocate | None = None
        """The compiled call whose tick's objects are still to be built."""
        self._one_call: CompiledAllocate | None = None
        """The run's compiled call (None: the layered calls)."""
        self._one_call_revision: int | None = None  # the formulation it was last built for
        super().__init__(effort_limit, solver, None, feasibility_tol)
        if isinstance(self.solver, ProxsuiteSolver):  # exact near a changed active set
            self.solver.initial_guess = "equality"
        self.gains = gains or WholeBodyGains()
        self.trunk = trunk or TrunkSway()
        self.gait = gait if gait is not None and gait.walking else None
        self.trunk_loop = trunk_loop if trunk_loop is not None and trunk_loop.adaptive else None
        self.control_period = float(control_period)
        self.joint_limit_horizon = float(joint_limit_horizon)
        self.ground = ground
        self.legged: LeggedController | None = None
        """The legged layer of the current run (floating-base robots with feet)."""
        self._user_tasks: dict[str, tuple[Any, float | np.ndarray]] = {}
        self._user_contacts: dict[str, Contact] = {}
        self.tick_solver = TickSolver()
        """Solves the lean path's ticks from their arrays: compiled where active."""
        self._reference: Reference | None = None
        self.last_tick: TickSolution | None = None
        """The latest lean tick's :class:`~wbc.wholebody.arrays.TickSolution`."""

    # -- the user's additions -------------------------------------------------------------

    def add_task(self, name: str, task: Any, weight: float | np.ndarray = 1.0) -> Any:
        """Add a task of your own to this and every later run's QP (see
        :class:`~wbc.wholebody.formulation.WholeBodyFormulation`); returns it. Its target is
        its own attribute: set it between ticks, or in the task's ``residual``."""
        if name in self._user_tasks:
            raise ValueError(f"qp_wbc has a task named {name!r} already")
        if self._form is not None:
            self._form.add_task(name, task, weight)
        self._user_tasks[name] = (task, weight)
        return task

    def add_contact(self, name: str, contact: Contact) -> Contact:
        """Add a contact of your own (any :class:`~wbc.wholebody.contacts.Contact`) to this
        and every later run's QP; returns it. Its forces are regularized towards
        ``contact.target`` and enter the least-norm split of the trunk's wrench."""
        if name in self._user_contacts:
            raise ValueError(f"qp_wbc has a contact named {name!r} already")
        if self._form is not None:
            self._form.add_contact(name, contact)
            self._index_contacts()
        self._user_contacts[name] = contact
        return contact

    @property
    def contacts(self) -> tuple[Contact, ...]:
        """The current run's contacts (the robot's feet first, in its order)."""
        return self._form.contacts if self._form is not None else ()

    def after_tick(self) -> None:
        """Once the tick's efforts are out: the legged layer's work for the next ticks (the
        force MPC's problem, when one fell due: :meth:`LeggedController.after_tick
        <wbc.legged.plan.LeggedController.after_tick>`). Optional: the next tick does it
        first otherwise, with the same numbers. The MPC's worker having ended is left to
        that next tick, whose ``allocate`` reports it and falls back, as any failure inside
        a tick; a problem that fails otherwise counts as a failed solve
        (:meth:`~wbc.legged.force_plan.ForcePlanner.submit_deferred`)."""
        if self.legged is not None:
            try:
                self.legged.after_tick()
            except WorkerError:
                pass  # (raised again, and reported, by the next tick's allocate)

    @property
    def stepper(self):
        """The gait's stepper of the current run, or None (standing)."""
        return self.legged.stepper if self.legged is not None else None

    @property
    def force_planner(self):
        """The force MPC of the current run, or None."""
        return self.legged.force_planner if self.legged is not None else None

    @property
    def trunk_l1(self) -> TrunkL1 | None:
        """The trunk task's L1 loop of the current run (built at its first tick)."""
        return self.legged.trunk_l1 if self.legged is not None else None

    # -- structure --------------------------------------------------------------------

    def formulation(self, robot: Robot) -> WholeBodyFormulation:
        """Contacts at the robot's feet; tool/trunk/posture/effort (and swing) tasks; the
        user's tasks and contacts; the legged layer of the run."""
        g = self.gains
        nv = robot.model.nv
        if not np.array_equal(self.selection, np.eye(nv)[robot.actuated]):
            raise ValueError("qp_wbc takes the robot's own actuation (S picks the actuated "
                             "joints): its efforts are rows of the equations of motion")
        planned = self.gait is not None and self.gait.mpc.enabled and robot.floating_base
        force_weight = self.gait.mpc.tracking_weight if planned else g.force_weight
        form = WholeBodyFormulation(robot, self.limit, self.joint_limit_horizon)
        walking = self.gait is not None and robot.floating_base and bool(robot.contact_frames)
        terms = add_builtin_terms(form, robot, g, force_weight, walking)
        self.feet, self.swing_tasks = terms.feet, terms.swing
        self.tool_task, self.trunk_task = terms.tool, terms.trunk
        self.posture_task, self.effort_task = terms.posture, terms.effort
        self._trunk_rows = index_rows(terms.trunk.indices.tolist()) if terms.trunk else None
        self._posture_rows = index_rows(terms.posture.indices.tolist())
        self.legged = None
        if robot.floating_base and self.feet:
            first = self.feet[0]
            lower, upper = (bound[:3] for bound in first.stance_bounds)  # one foot's
            self.legged = LeggedController(
                robot.model, tuple(robot.contact_frames), self.gait, self.trunk, g.trunk_kp,
                g.trunk_kd, self.trunk_loop, self.control_period,
                ForceCone(first.pyramid, lower, upper), self.compiled and self.lean,
                self.ground)
        for name, contact in self._user_contacts.items():
            form.add_contact(name, contact)
        for name, (task, weight) in self._user_tasks.items():
            form.add_task(name, task, weight)
        self._projection_inverse_weight = projection_inverse_weight(robot, g)
        self._q_nominal: np.ndarray | None = None
        self._last_tau: np.ndarray | None = None
        self._reference = None
        self.tick_solver.forget()
        self.last_tick = None
        self._feet_frames = tuple(robot.contact_frame_ids)
        ends = np.cumsum([c.feet for c in self.feet]).tolist()
        self._foot_spans = [(c, stop - c.feet, stop) for c, stop in zip(self.feet, ends,
                                                                        strict=True)]
        """Each built-in contact with the robot's feet it stands on (first, stop)."""
        self.plan = None
        self._pending_step = self._one_call = self._one_call_revision = None
        self._form = form
        self._index_contacts()
        return form

    def _index_contacts(self) -> None:
        """The entries of x each contact's forces occupy, relative to block ``"f"``."""
        form = self._form
        start = form.layout.slice("f").start
        self._force_rows = [(c, slice(c.force_slice.start - start, c.force_slice.stop - start))
                            for c in form.contacts]
        self._force_size = form.layout.slice("f").stop - start

    @property
    def dynamics(self):
        """The equations of motion of the current run's QP, at the latest tick."""
        dynamics = self._form.dynamics
        if self._ctx.kin is not None and not dynamics.is_current(self._ctx):
            dynamics.update(self._ctx)  # the lean path needs no copy of its own
        return dynamics

    def formulation_qp(self):
        """The latest tick's QP assembled from the formulation's terms (a
        :class:`~wbc.qp.problem.DenseQP`): what the tick solved, for inspection; on the
        lean path (:attr:`lean_path`) nothing else assembles it."""
        self.dynamics  # noqa: B018 - brought up to date for the terms
        return self._form.build(self._ctx)

    def efforts(self, x: np.ndarray) -> np.ndarray:
        """tau = S (M a + h - J_c^T f) at this tick for the decision x = [a; f] (na,)."""
        ref = self._reference
        if self.lean_path and ref is not None:
            tick = self.last_tick
            if tick is not None and x is tick.result.x:  # the tick's own solution
                return tick.tau
            return efforts(self.tick_solver.structure, self.tick_arrays, ref.dynamics, x)
        return self._form.dynamics.efforts(x)

    # -- per tick -------------------------------------------------------------------

    def allocate(self, force: np.ndarray, kin) -> AllocationResult:
        """This tick's efforts (see :class:`~wbc.qp.allocators.QPAllocator`): in one
        compiled call where the run qualifies (:mod:`wbc.wholebody.compiled_allocate`),
        else through the layered calls."""
        step = self._one_call
        if step is not None:
            if step.current(self, kin):
                result = step.allocate(self, force, kin)
                if result is not None:
                    return result
            else:  # (a change since it was built: rebuilt after this tick)
                self._one_call = self._one_call_revision = None
        if self._pending_step is not None:  # the latest tick's objects, before this one's
            self._pending_step.settle(self)
        result = super().allocate(force, kin)
        if self._one_call is None and self.fused and self._form is not None \
                and self._one_call_revision != self._form.revision \
                and self._q_nominal is not None:
            self._one_call_revision = self._form.revision
            self._one_call = CompiledAllocate.build(self, kin)
        return result

    def prepare(self, ctx: TickContext) -> None:
        """M, h; the legged plan; the tick's arrays (:class:`~wbc.wholebody.tick.TickArrays`).
        Off the lean path also a_des (paper mapping) and the consistent references a_ref,
        f_ref, tau_ref (:mod:`wbc.wholebody.tick`), written into the tasks' and the
        contacts' targets for the formulation's terms; on it, :meth:`solve_prepared`
        computes them with the solution."""
        kin = ctx.kin
        structure = self._tick_structure()
        m = ctx.mass_matrix = kin.mass_matrix()
        if self._q_nominal is None:
            self._q_nominal = kin.q.copy()
        ctx.nonlinear_effects = kin.nonlinear_effects()
        plan = self.legged.plan(kin, m) if self.legged is not None else None
        self.plan: LeggedPlan | None = plan
        """The legged plan of the latest tick (None without a legged layer)."""
        forces, stacked = None, kin.stacked(self._feet_frames) if self.lean_path else ()
        caps = None
        if plan is not None:
            frames, caps = plan.contact_frames, plan.force_upper
            stance = plan.stance
            for contact, foot, stop in self._foot_spans:  # (a sole stands on 4 feet)
                down = bool(stance[foot]) if stop == foot + 1 else all(stance[foot:stop])
                contact.active = down
                contact.rotation = None if frames is None or not down else frames[foot]
                contact.cap = None if caps is None else caps[3 * foot:3 * stop]
            for swing in self.swing_tasks:
                swing.target = plan.swing_acceleration.get(swing.contact.index)
            forces = plan.force_reference
            if frames is not None:  # world -> each stance foot's ground axes
                rotations = [c.rotation for c in self.feet]
                dims = [c.force_dim for c in self.feet]
                if forces is not None:
                    forces = to_contact_axes(forces, rotations, dims)
                if stacked:
                    stacked = tuple(to_contact_axes(part, rotations, dims)
                                    for part in stacked)
        form = self._form
        arrays = self.tick_arrays = TickArrays.of_formulation(
            form, ctx, structure, self.swing_tasks, forces,
            self._posture_acceleration(kin, plan), *(stacked or (None, None)), caps)
        """The latest tick's arrays (the seam of :mod:`wbc.wholebody.tick`)."""
        if self.lean_path:
            return
        tool = self._tool = tool_acceleration(structure, arrays)
        ref = self._reference = consistent_reference(structure, arrays, tool.acceleration)
        self._write_targets(tool, ref)
        form.dynamics.update(ctx)  # M, h and the contact Jacobians, for the terms

    def _rotations(self) -> list[np.ndarray | None]:
        """Each contact's frame (:attr:`~wbc.wholebody.contacts.Contact.rotation`)."""
        return [c.rotation for c in self._form.contacts]

    def _write_targets(self, tool: ToolMapping, ref: Reference) -> None:
        """The tick's a_des and references into the built-in tasks' and contacts' targets
        (what the formulation's terms read, and what a user inspects: every tick, on
        either path; slices where the indices are consecutive)."""
        self.tool_task.target[:] = tool.acceleration
        if self.trunk_task is not None:
            self.trunk_task.target[:] = ref.a_ref[self._trunk_rows]
        self.posture_task.target[:] = ref.a_ref[self._posture_rows]
        for contact, rows in self._force_rows:
            contact.target[:] = ref.f_ref[rows]
        self.effort_task.target[:] = ref.tau_ref

    @property
    def lean_path(self) -> bool:
        """Whether this run's ticks are solved from their arrays (:func:`~wbc.wholebody.tick.
        solve_from_reference`) rather than from the formulation's terms: with the built-in
        tasks and contacts only, when :attr:`lean` is on."""
        return self.lean and not self._user_tasks and not self._user_contacts

    @property
    def compiled_path(self) -> bool:
        """Whether this run's ticks go through the compiled tick
        (:mod:`wbc.wholebody.native`): on the :attr:`lean_path`, with :attr:`compiled` on,
        the extension active and the ProxSuite backend."""
        return self.tick_solver.compiled is not None

    def solve_prepared(self) -> tuple[SolveResult, DenseQP | None, float] | None:
        """The tick solved from its arrays (:attr:`lean_path`), else None (the
        formulation assembles it). With :attr:`shortcuts` off, the QP from the arrays goes
        straight to the backend."""
        if not self.lean_path:
            return None
        solution, qp = self.tick_solver.solve(self.tick_arrays, self.shortcuts)
        self._tool, self._reference = solution.tool, solution.reference
        self._write_targets(solution.tool, solution.reference)
        self.last_tick = solution  # (the latest lean tick's TickSolution)
        return (solution.result, qp if solution.path == "qp" else None,
                solution.assembly_time_s)

    def reference_solution(self) -> np.ndarray | None:
        """x_ref = (a_ref, f_ref) of this tick: it zeroes every built-in task and, with the
        least-norm forces, meets every equality (the first shortcut's candidate)."""
        return None if self._reference is None else self._reference.x_ref

    @property
    def references(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(a_ref (nv,), tau_ref (na,)) of the latest tick: the consistent reference."""
        ref = self._reference
        return (None, None) if ref is None else (ref.a_ref, ref.tau_ref)

    def _tick_structure(self) -> TickStructure:
        """The run's :class:`~wbc.wholebody.arrays.TickStructure`, rebuilt after any
        change of the formulation (a weight, a task, a contact)."""
        return self.tick_solver.update(
            self._form, self.solver, self.limit, self._projection_inverse_weight,
            self.swing_tasks[0].name if self.swing_tasks else None,
            self.compiled and self.lean,
            [f"task {n!r}" for n in self._user_tasks]
            + [f"contact {n!r}" for n in self._user_contacts])

    def _posture_acceleration(self, kin, plan: LeggedPlan | None) -> np.ndarray:
        """PD accelerations towards the start posture (nv,), with the legged plan's trunk
        rows on a floating base."""
        g = self.gains
        assert self._q_nominal is not None
        dq = pin.difference(kin.robot.model, kin.q, self._q_nominal)
        a = g.posture_kp * dq - g.posture_kd * kin.v
        if plan is not None:
            a[:6] = plan.trunk_acceleration
        return a

    # -- results ----------------------------------------------------------------------

    def applied_force(self, kin: TaskKinematics, generalized: np.ndarray,
                      result: SolveResult | None, fallback: bool) -> np.ndarray:
        """The F whose paper mapping gives the tool acceleration the solution commits to."""
        ref, tool = self._reference, getattr(self, "_tool", None)
        if fallback or result is None:
            a = None if ref is None else ref.a_ref
        else:
            a = result.x[self._form.layout.slice("a")] if self._form else None
            self._last_tau = self.efforts(result.x).copy()
        if self.legged is not None and a is not None:
            self.legged.observe(self._ctx.kin.v, a)
        if a is None or not np.isfinite(a).all() or tool is None:
            return np.zeros(kin.jacobian.shape[0])
        tick = self.last_tick
        if not fallback and tick is not None and tick.applied_force is not None \
                and result is tick.result:  # the lean tick computed it with its solution
            return tick.applied_force
        return tool.force(kin.jacobian, a)

    def _result(self, kin: TaskKinematics, tau: np.ndarray, result: SolveResult | None,
                fallback: bool, status: str | None = None) -> AllocationResult:
        """The tick's result, with ``info["contact_forces"]`` (the solution's contact
        forces, block ``"f"``, in world axes [N]; absent on a fallback), on shaped ground
        ``info["trunk_reference"]`` (:attr:`LeggedPlan.trunk_reference`) and ``info["mpc_plan"]``
        (``"ok"`` or the failure) on the ticks a force MPC plan arrived at."""
        out = super()._result(kin, tau, result, fallback, status)
        if result is not None and not fallback and self._form is not None:
            forces = result.x[self._form.layout.slice("f")]
            out.info["contact_forces"] = to_contact_axes(
                forces, self._rotations(), [c.force_dim for c in self._form.contacts],
                inverse=True).copy()
        planner = self.force_planner
        if planner is not None and planner.last_arrival is not None:
            out.info["mpc_plan"] = planner.last_arrival
        if self.plan is not None and self.plan.trunk_reference is not None:
            out.info["trunk_reference"] = self.plan.trunk_reference
        return out

    def _fallback(self, ctx: TickContext, reason: str,
                  result: SolveResult | None) -> AllocationResult:
        """The consistent reference tau_ref (clipped), else the last good efforts."""
        self.failures += 1
        logger.log(failure_level(self.failures),
                   "qp_wbc (%s): QP failed (%s); applying the reference efforts%s",
                   self.solver.name, reason, LATER_FAILURES)
        tau = None if self._reference is None else self._reference.tau_ref
        if tau is None or not np.isfinite(tau).all():
            tau = self._last_tau if self._last_tau is not None else np.zeros(self.limit.shape)
        tau = np.clip(tau, -self.limit, self.limit)
        return self._result(ctx.task, tau, result, fallback=True, status=reason)

"""``qp_wbc``'s allocate in one compiled call.

On a tick, :meth:`WholeBodyAllocator.allocate
<wbc.wholebody.allocator.WholeBodyAllocator.allocate>` does, in Python around the compiled
seam: M and h, the legged plan, the posture PD, the joint-limit bounds, the tick's arrays,
the seam's call, the solution's objects, the task targets, the checks, the clip and the
result. :class:`CompiledAllocate` does all of it but the legged plan in one call of the
extension's ``AllocateStep`` (C++: ``wbc/wholebody/native/allocate_step.cpp``, the same
formulas in the same order on the same compiled seam), and builds only the
:class:`~wbc.allocation.AllocationResult`. Standing with a still trunk reference, its PD
(the plan's only per-tick work) is in that call too; otherwise the legged layer's
:meth:`~wbc.legged.plan.LeggedController.plan` runs first, in Python, and its stance,
swing targets, trunk acceleration, planned forces and caps are handed in. What a user or a
test may still read from the allocator after the tick (its ``tick_arrays``,
``last_tick``, ``plan``, ``references``, the QP it solved) is built from the call's buffer
when first read (:meth:`CompiledAllocate.settle`), so it is the same as on the layered
path; the built-in tasks' and contacts' targets are written in place by the call itself.

It applies (:meth:`CompiledAllocate.build` returns one) when the run is on the compiled lean
path (the built-in tasks and contacts, ProxSuite, the extension built), the robot's
kinematics come from the compiled pass, the contacts are point feet and the ground is flat
(or the base is fixed). Any other run, and the run's first tick (which fixes the start
pose), take the layered path. A tick the call cannot finish (non-finite input, its solve
failed or violates the QP beyond the allocator's tolerance, the tool mapping is not
positive definite, a singular system) is finished by the layered code: the same fallback,
the same reason, the same counts. The two give the same efforts to 1e-9 tick by tick
(``tests/test_compiled_allocate.py``).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np

from robots.extension import extension
from wbc.allocation import AllocationResult
from wbc.legged.plan import LeggedPlan
from wbc.legged.trunk import trunk_pose
from wbc.qp.shortcuts import PATHS, path_of
from wbc.wholebody.arrays import TickArrays
from wbc.wholebody.native import solution_of

if TYPE_CHECKING:
    from robots.kinematics import Kinematics
    from wbc.wholebody.allocator import WholeBodyAllocator

_A_DES, _A_REF, _F_REF, _TAU_REF = range(4)
"""The sources of the targets the compiled call writes (module.cpp's PyAllocateStep)."""


class CompiledAllocate:
    """One run's compiled allocate (see the module docstring); built by :meth:`build`
    after the run's first tick."""

    def __init__(self, alloc: WholeBodyAllocator, kin: Kinematics) -> None:
        module = extension()
        compiled = alloc.tick_solver.compiled
        structure = alloc.tick_solver.structure
        assert compiled is not None and structure is not None and alloc._q_nominal is not None
        form, g = alloc._form, alloc.gains
        limits = form.joint_limits
        self.standing = self._is_standing(alloc)
        """The plan is the call's own (every foot down, the still trunk PD), else the
        legged layer's, each tick."""
        tracker = alloc.legged.tracker if alloc.legged is not None else None
        if tracker is not None and self.standing:
            path = tracker.planar(0.0)
            start_translation, start_rotation = tracker._start_translation, \
                tracker._start_rotation
            trunk_kp, trunk_kd = tracker.kp, tracker.kd
        else:
            path, start_translation, start_rotation = (0.0,) * 9, np.zeros(3), np.eye(3)
            trunk_kp = trunk_kd = 0.0
        if limits.active:
            bound_q, bound_v = limits._iq, limits._iv
            q_min, q_max, horizon = limits._q_min, limits._q_max, float(limits.horizon)
        else:
            bound_q = bound_v = np.zeros(0, dtype=np.int64)
            q_min = q_max = np.zeros(0)
            horizon = float(alloc.joint_limit_horizon)
        targets = [(alloc.tool_task.target, _A_DES, np.arange(alloc.tool_task.target.shape[0])),
                   (alloc.posture_task.target, _A_REF, alloc.posture_task.indices),
                   (alloc.effort_task.target, _TAU_REF, np.arange(structure.na))]
        if alloc.trunk_task is not None:
            targets.append((alloc.trunk_task.target, _A_REF, alloc.trunk_task.indices))
        for contact, rows in alloc._force_rows:
            targets.append((contact.target, _F_REF, np.arange(rows.start, rows.stop)))
        contact_row, observes_trunk = self._contact_row(alloc, kin), self._observes_trunk(alloc)
        f = np.ascontiguousarray
        self._step = module.AllocateStep(
            compiled._tick, kin._compiled._pass, f(alloc._q_nominal, dtype=float),
            float(g.posture_kp), float(g.posture_kd), structure.floating_base, float(trunk_kp),
            float(trunk_kd), [float(p) for p in path], f(start_translation, dtype=float),
            f(start_rotation, dtype=float), f(bound_q, dtype=np.int64),
            f(bound_v, dtype=np.int64), f(q_min, dtype=float), f(q_max, dtype=float),
            horizon, horizon**2, f(alloc.limit, dtype=float),
            f(alloc._saturation_level, dtype=float), float(alloc.feasibility_tol),
            contact_row, observes_trunk,
            [(target, source, f(rows, dtype=np.int64)) for target, source, rows in targets])
        self.compiled, self.revision, self.robot = compiled, form.revision, kin.robot
        self.limit, self.feasibility_tol = alloc.limit, alloc.feasibility_tol
        self._rows = slice(contact_row, contact_row + structure.nf)
        """The contacts' rows in the kinematics pass's stacked Jacobians and biases."""
        self._stance = np.ones(len(form.contacts), dtype=bool)
        self._stance.setflags(write=False)
        self._forces = form.layout.slice("f")
        self._realized = (structure.na + structure.nv * (structure.nv + 2)
                          + 2 * len(structure.joint_bounds)) \
            if observes_trunk else None
        """Where the trunk's realized accelerations start in the call's buffer, after the
        seam's parts (None: the call does not compute them)."""
        self._solver_name = alloc.solver.name
        self._pending: tuple | None = None
        self.ticks = 0
        """How many ticks took this step."""

    def _observes_trunk(self, alloc: WholeBodyAllocator) -> bool:
        """Whether the call computes the accelerations the trunk's L1 loop is told (as
        :meth:`LeggedController.observe <wbc.legged.plan.LeggedController.observe>` does,
        with the extension's formula)."""
        legged = alloc.legged
        return (not self.standing and legged is not None and legged.trunk_l1 is not None
                and legged._compiled_acceleration)

    @staticmethod
    def _contact_row(alloc: WholeBodyAllocator, kin: Kinematics) -> int:
        return 3 * kin._first_row(alloc._feet_frames) if alloc.feet else 0

    # -- when it applies ----------------------------------------------------------------

    @classmethod
    def build(cls, alloc: WholeBodyAllocator, kin: Kinematics) -> CompiledAllocate | None:
        """The run's step, or None where it does not apply (the module docstring)."""
        module = extension()
        structure, compiled = alloc.tick_solver.structure, alloc.tick_solver.compiled
        if module is None or not hasattr(module, "AllocateStep") or compiled is None \
                or structure is None or not alloc.lean_path or alloc._q_nominal is None:
            return None
        if structure.rigid_motion or kin._compiled is None \
                or kin._row(kin.robot.ee_frame_id) < 0:
            return None
        if alloc.feet and kin._first_row(alloc._feet_frames) < 0:
            return None
        legged = alloc.legged
        if legged is not None:
            if legged.ground is not None or legged.tracker is None:
                return None
        elif structure.floating_base:
            return None
        return cls(alloc, kin)

    @staticmethod
    def _is_standing(alloc: WholeBodyAllocator) -> bool:
        """Whether the plan is every foot down and the trunk PD of a still reference, which
        the compiled call computes itself."""
        legged = alloc.legged
        if legged is None:
            return True
        tracker = legged.tracker
        return (legged.stepper is None and legged.force_planner is None
                and legged.trunk_loop is None and tracker.path is None
                and tracker._compiled_pd is not None and tracker.sway.still)

    def current(self, alloc: WholeBodyAllocator, kin: Kinematics) -> bool:
        """Whether this tick can take the step: the same formulation, compiled tick,
        robot, effort limits and feasibility tolerance as when it was built."""
        return (alloc._form.revision == self.revision and kin.robot is self.robot
                and alloc.tick_solver.compiled is self.compiled and kin._compiled is not None
                and alloc.lean_path and alloc.limit is self.limit
                and alloc.feasibility_tol == self.feasibility_tol)

    # -- one tick -----------------------------------------------------------------------

    def allocate(self, alloc: WholeBodyAllocator, force: np.ndarray,
                 kin: Kinematics) -> AllocationResult | None:
        """The tick's result, or None: the layered path is to take this tick (non-finite
        input, which the call checks as :meth:`QPAllocator.allocate
        <wbc.qp.allocators.QPAllocator.allocate>` does, or a system the call could not
        solve: the layered path redoes the tick and reports it as it does)."""
        start = time.perf_counter()
        task = kin.task
        force = np.asarray(force, float)
        compiled = self.compiled
        if alloc.solver.generation != compiled._generation:  # (as CompiledTick.solve)
            compiled._tick.reset()
            compiled._generation = alloc.solver.generation
        frames = kin._computed
        plan = swing_target = None
        planning = 0.0
        if self.standing:
            out = self._step.step(kin.q, kin.v, force, task.jacobian, task.bias_acceleration,
                                  frames.jacobians, frames.biases, alloc.shortcuts)
        else:
            if not math.isfinite(force.dot(force) + kin.q.dot(kin.q) + kin.v.dot(kin.v)
                                 + np.add.reduce(task.jacobian, axis=None)):
                return None  # (before the plan, as the layered path)
            try:
                plan, swing_target = self._plan(alloc, kin)
            except Exception as exc:  # (as the layered path's: never crash a run)
                return self._exception(alloc, kin, force, None,
                                       f"exception: {type(exc).__name__}: {exc}")
            planning = time.perf_counter() - start
            out = self._step.step(kin.q, kin.v, force, task.jacobian, task.bias_acceleration,
                                  frames.jacobians, frames.biases, alloc.shortcuts,
                                  plan.stance, swing_target, plan.trunk_acceleration,
                                  plan.force_reference, plan.force_upper)
        if out[0] is None:
            if out[1] == "non-finite input":  # (standing: nothing computed) the layered tick
                return None
            return self._exception(alloc, kin, force, plan,  # a singular system
                                   f"exception: LinAlgError: {out[1]}")
        buffer, m, ok, success, status, iterations, solve_time, assembly_time, objective, \
            path, violation, prepare_time, saturated = out
        alloc._pending_step = self
        self._pending = (buffer, m, out, kin, force, frames.jacobians[self._rows],
                         frames.biases[self._rows], plan, swing_target)
        self.ticks += 1
        views = compiled.views(force.shape[0], m)
        tau = buffer[views[9]]
        alloc._last_tau = tau
        applied = buffer[views[10]]
        if not ok or not math.isfinite(applied[0]):
            return self._finish(alloc, kin)  # (settles this tick first)
        s = compiled.structure
        extra = views[13][0].stop
        clipped = buffer[extra:extra + s.na]
        x = buffer[views[8]]
        legged = alloc.legged
        if plan is not None and legged.trunk_l1 is not None:  # (the layered applied_force's)
            if self._realized is not None:  # (LeggedController.observe's, from the call)
                legged.trunk_l1.observe(buffer[extra + self._realized:
                                               extra + self._realized + 3])
            else:
                legged.observe(kin.v, x[:s.nv])
        info = {"status": status, "iterations": iterations, "solve_time_s": solve_time,
                "objective": objective, "fallback": False, "solver": self._solver_name,
                "prepare_time_s": planning + prepare_time,
                "build_time_s": max(time.perf_counter() - start - planning - prepare_time
                                    - solve_time, 0.0),
                "path": PATHS[path], "contact_forces": x[s.nv:s.nv + s.nf].copy()}
        planner = legged.force_planner if legged is not None else None
        if planner is not None and planner.last_arrival is not None:
            info["mpc_plan"] = planner.last_arrival
        return AllocationResult(tau=clipped, applied_force=applied, saturated=saturated,
                                info=info)

    def _exception(self, alloc: WholeBodyAllocator, kin: Kinematics, force: np.ndarray,
                   plan: LeggedPlan | None, reason: str) -> AllocationResult:
        """A tick that raised (the legged plan, or a singular system in the call): the
        layered path's fallback for an exception, whose reference is then the latest
        tick's."""
        if alloc._pending_step is not None:
            alloc._pending_step.settle(alloc)
        ctx = alloc._ctx
        ctx.kin, ctx.force = kin, force
        if plan is not None:
            alloc.plan = plan
        alloc._path, alloc._phase, alloc.last_solution = "none", (0.0, 0.0), None
        return alloc._fallback(ctx, reason, None)

    def _finish(self, alloc: WholeBodyAllocator, kin: Kinematics) -> AllocationResult:
        """A tick the call could not finish (a failed or violating solve, a tool mapping not
        positive definite): the layered code's checks, fallback and result on the tick's
        settled objects."""
        self.settle(alloc)
        ctx, result = alloc._ctx, alloc.last_solution
        alloc._path = path_of(result)
        alloc._phase = (0.0, 0.0)
        qp = self.compiled.qp if alloc.last_tick.path == "qp" else None
        reason = alloc._check_solution(result, qp)
        if reason:
            return alloc._fallback(ctx, reason, result)
        tau = np.minimum(np.maximum(alloc.efforts(result.x), -alloc.limit), alloc.limit)
        return alloc._result(kin.task, tau, result, fallback=False)

    def settle(self, alloc: WholeBodyAllocator) -> None:
        """Write the pending tick's objects into ``alloc`` (what the layered path leaves
        there): the tick's arrays, its solution, the plan, the context's M and h."""
        pending, self._pending = self._pending, None
        alloc._pending_step = None
        if pending is None:
            return
        buffer, m, out, kin, force, contact_jacobian, contact_bias, plan, swing_target = \
            pending
        compiled, s = self.compiled, self.compiled.structure
        views = compiled._views[m]
        extra = views[13][0].stop + s.na
        nv, nb = s.nv, len(s.joint_bounds)
        mass = buffer[extra:extra + nv * nv].reshape(nv, nv)
        extra += nv * nv
        h, a_post = buffer[extra:extra + nv], buffer[extra + nv:extra + 2 * nv]
        extra += 2 * nv
        lower, upper = buffer[extra:extra + nb], buffer[extra + nb:extra + 2 * nb]
        if swing_target is None:
            swing_target = self._no_swing(s)
        task = kin.task
        if plan is None:
            stance, forces, caps = self._stance, None, None
        else:
            stance, forces, caps = plan.stance.copy(), plan.force_reference, plan.force_upper
        arrays = TickArrays(mass, h, force, task.jacobian, task.bias_acceleration,
                            contact_jacobian, contact_bias, stance, swing_target, a_post,
                            forces, lower, upper, caps)
        ctx = alloc._ctx
        ctx.kin, ctx.force, ctx.mass_matrix, ctx.nonlinear_effects = kin, force, mass, h
        solution = solution_of(compiled, arrays, buffer, m, out[3:10])
        alloc.tick_arrays = arrays
        alloc.last_tick = solution
        alloc.last_solution = solution.result
        alloc._tool, alloc._reference = solution.tool, solution.reference
        legged = alloc.legged
        if plan is not None:
            alloc.plan = plan
        elif legged is not None:
            legged._q = kin.q
            alloc.plan = LeggedPlan(stance=legged._all_down, swing_acceleration={},
                                    trunk_acceleration=a_post[:6].copy(),
                                    force_reference=None, trunk_pose=trunk_pose(kin.q))
        else:
            alloc.plan = None

    def _plan(self, alloc: WholeBodyAllocator, kin: Kinematics
              ) -> tuple[LeggedPlan, np.ndarray | None]:
        """The legged layer's plan of this tick, and the swing feet's targets (nc, 3) (None:
        no foot in the air with one), the contacts' and swing tasks' flags and targets
        set as the layered ``prepare`` sets them."""
        plan = alloc.legged.plan(kin, None)
        stance, caps = plan.stance, plan.force_upper
        for contact, foot, _ in alloc._foot_spans:  # (point feet: one foot a contact)
            contact.active = bool(stance[foot])
            contact.rotation = None
            contact.cap = None if caps is None else caps[3 * foot:3 * foot + 3]
        swing_target = None
        for swing in alloc.swing_tasks:
            target = swing.target = plan.swing_acceleration.get(swing.contact.index)
            if target is not None and not swing.contact.active:
                if swing_target is None:  # (a copy of the all-NaN targets: cheaper)
                    swing_target = self._no_swing(self.compiled.structure).copy()
                swing_target[swing.contact.index] = target
        return plan, swing_target

    def _no_swing(self, s) -> np.ndarray:
        """The structure's read-only all-NaN swing targets (as the layered path's)."""
        no_swing = s.cache.get("no_swing")
        if no_swing is None or no_swing.shape[0] != len(self._stance):
            no_swing = np.full((len(self._stance), 3), np.nan)
            no_swing.setflags(write=False)
            s.cache["no_swing"] = no_swing
        return no_swing


class SettledAttribute:
    """An attribute of ``qp_wbc``'s latest tick that a compiled call leaves to be built when
    first read: reading it settles the pending tick (:meth:`CompiledAllocate.settle`)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.slot = "_settled_" + name.lstrip("_")

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        if obj._pending_step is not None:
            obj._pending_step.settle(obj)
        return obj.__dict__.get(self.slot)

    def __set__(self, obj, value) -> None:
        obj.__dict__[self.slot] = value

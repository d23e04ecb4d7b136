"""The stance forces of a walking ``qp_wbc`` planned by the convex MPC.

:class:`ForcePlanner` plans with :class:`~wbc.legged.mpc.ConvexMPC` every ``step`` seconds,
and at once when the set of stance feet changes, on the controller's model:

* the body is the whole robot: its total mass, its centroidal inertia (world axes) and its
  centre of mass at the measured state (Pinocchio's ``ccrba`` and ``centerOfMass`` on a
  ``Data`` of its own, so the tick's kinematics pass is left alone);
* the state is the trunk's roll, pitch and yaw, the CoM position and velocity and the
  trunk's angular velocity (world frame);
* the reference is the trunk reference of ``qp_wbc`` along the horizon (start pose, the
  gait's path, the trunk sway), carried by the CoM at its current offset from the trunk;
  the position and velocity weights apply along the reference's heading;
* the schedule and the foot positions over the horizon come from the gait
  (:meth:`~wbc.legged.stepping.Stepper.horizon`, whose first step is the current stance);
* an extra wrench on the body (from the trunk's L1 loop) enters the prediction as a known
  constant wrench.

The problem is built from the state of the tick it is due at and solved off the tick
(:mod:`wbc.legged.mpc_worker`: a worker process, or inline with the same plans). With a
latency and :attr:`ForcePlanner.defer_submission` (the legged layer's), it is built and sent
after that tick's efforts are out (:meth:`ForcePlanner.submit_deferred`, from the state
captured at the tick: the same numbers, off the tick's path from state to efforts); the plan
is used from ``gait.mpc.latency`` ticks later on, as a robot's planner running beside its
control loop would deliver it. While the plan for a new stance is on its way, the current
plan's step made for that stance serves (up to :data:`LOOKAHEAD_STEPS` ahead). The plan's
forces of the current step are the whole-body QP's force reference ``f_ref``; its force task
then weighs ``tracking_weight``; with force ramps (``gait.force_ramp``) the plan's steps are
joined linearly in time and its normal forces capped as the QP's are, a stance change
between two plans changes no foot's reference but the switching one's, and a plan that
arrives takes over from the one it replaces linearly over the ramp's duration. A failed
solve is logged and counted (:attr:`ForcePlanner.failures`) and retried at the next step;
meanwhile the last plan serves while its stance is the current one, and otherwise the
caller's least-norm split stands in.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from robots.errors import ConfigError
from wbc.failures import LATER_FAILURES, failure_level
from wbc.legged.mpc import MPCPlan, MPCSettings
from wbc.legged.mpc_worker import PlanArguments, PlanSolver, WorkerError, make_plan_solver
from wbc.legged.stepping import Stepper

if TYPE_CHECKING:
    from robots.kinematics import Kinematics

logger = logging.getLogger(__name__)

LOOKAHEAD_STEPS = 2
"""While the plan for a new stance is being solved, the current plan's steps up to this
many ahead that were made for that stance serve [-]."""

TrunkReference = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
"""times (n,) [s] -> the trunk reference at those times, each (n, 3): (roll, pitch, yaw)
[rad], their rates [rad/s], the trunk's position [m] and its velocity [m/s], world frame
(:meth:`~wbc.legged.trunk.TrunkTracker.references`)."""


class ForcePlanner:
    """The MPC's force reference for ``qp_wbc`` (see the module docstring).

    Args:
        settings: ``[gait.mpc]``.
        model: the controller's Pinocchio model (free-flyer root).
        feet: number of feet nf (the stepper's foot order).
        pyramid: a stance foot's friction pyramid, ``pyramid @ f <= 0`` (rows, 3) [-].
        stance_bounds: (lower, upper) of a stance foot's force (3,) [N].
        stepper: the gait state of the run.
        control_period: dt [s] (``gait.mpc.latency`` counts ticks of it).
    """

    def __init__(self, settings: MPCSettings, model: pin.Model, feet: int,
                 pyramid: np.ndarray, stance_bounds: tuple[np.ndarray, np.ndarray],
                 stepper: Stepper, control_period: float) -> None:
        self.settings, self.model, self.feet, self.stepper = settings, model, feet, stepper
        self.force_ramp = float(stepper.plan.force_ramp)
        """``gait.force_ramp`` [s]: the plan's normal forces are capped as the QP's are."""
        self.latency_s = settings.latency * float(control_period)
        """L dt [s]: from the state a plan is computed from to its first use."""
        if self.latency_s >= settings.step - 1e-12:
            raise ConfigError("gait.mpc.latency", settings.latency,
                              f"L dt = {self.latency_s:g} s must stay below gait.mpc.step = "
                              f"{settings.step:g} s (a plan must arrive before the next "
                              "is due)")
        self.solver: PlanSolver = make_plan_solver(settings, feet, pyramid, stance_bounds)
        """Where the plans are solved (a worker process or inline; the same plans)."""
        self._data = model.createData()
        self._plan: MPCPlan | None = None
        self._plan_time = -np.inf
        self._plan_stance: tuple[bool, ...] = ()  # the stance feet the plan was made for
        self._pending: tuple[float, tuple[bool, ...]] | None = None  # (time, stance) solving
        self._retry_time = -np.inf  # after a failed solve, the next attempt
        # with force ramps: (the reference's difference at a plan's arrival [N], when)
        self._fade: tuple[np.ndarray, float] | None = None
        self._deferred: tuple | None = None  # the due problem's state, until it is sent
        # a step's reference, the same on each of its ticks, and (plan, index, stance) of it
        self._step_key: tuple | None = None
        self._step_forces: np.ndarray | None = None
        self.defer_submission = False
        """Send a due problem at :meth:`submit_deferred` instead of at once, from the
        state captured at its tick; the caller then calls it before the stepper's next
        update (:class:`~wbc.legged.plan.LeggedController` does)."""
        self.solves = 0
        """MPC solves of the run that have arrived."""
        self.failures = 0
        """Solves that failed (logged; the next attempt comes a step later)."""
        self.last_solve_time_s = 0.0
        """Solve time of the plan that arrived at the latest tick [s] (0 on the others)."""
        self.last_wait_time_s = 0.0
        """How long the latest tick waited for its plan [s] (0 when none was due)."""
        self.last_arrival: str | None = None
        """The status of the plan that arrived at the latest tick (``"ok"`` or the
        backend's failure), None when none did."""

    @property
    def plan(self) -> MPCPlan | None:
        """The plan in use."""
        return self._plan

    def close(self) -> None:
        """Release the solver (a worker process keeps serving other planners)."""
        self.solver.close()

    def forces(self, kin: Kinematics, t: float, stance_now: np.ndarray,
               trunk_reference: TrunkReference,
               wrench: np.ndarray | None = None) -> np.ndarray | None:
        """This tick's force reference (3 nf,) [N, world] for the stance feet
        ``stance_now`` (nf,) bool (zero for the others), or None when no plan fits the
        current stance.

        A plan is due every ``step``, and at once when the stance changes; its problem is
        built from this tick's state and submitted, and the plan is used from the tick L
        later (``gait.mpc.latency``) on, indexed from the time it was computed for."""
        self.last_solve_time_s = self.last_wait_time_s = 0.0
        self.last_arrival = None
        if self._deferred is not None:  # (a caller that did not send it: now, or refused)
            self.submit_deferred()
        stance = tuple(np.asarray(stance_now, bool).tolist())  # (Python bools)
        if self._pending is not None and t >= self._pending[0] + self.latency_s - 1e-9:
            before = (self._plan, self._plan_time)
            self._arrive()
            if self.force_ramp > 0.0 and before[0] is not None and self._plan is not before[0]:
                # the reference the replaced plan gave now, faded out over the ramp
                self._fade = (self._ramped(*before, t, stance)
                              - self._joined(self._plan, self._plan_time, t, stance), t)
        due = (self._plan is None or stance != self._plan_stance
               or t - self._plan_time >= self.settings.step - 1e-9)
        if due and self._pending is None and t >= self._retry_time - 1e-9:
            self._deferred = (kin.q.copy(), kin.v.copy(), self.stepper.feet_now(kin), t,
                              trunk_reference, None if wrench is None else wrench.copy(),
                              self.stepper.updates)
            self._pending = (t, stance)
            if not self.defer_submission or self.latency_s == 0.0:
                self.submit_deferred()
            if self.latency_s == 0.0 and self._pending is not None:
                self._arrive()
        plan = self._plan
        if plan is None or t - self._plan_time >= self.settings.horizon * self.settings.step:
            return None  # no plan, or it has run out
        if self.force_ramp > 0.0:
            return self._ramped(plan, self._plan_time, t, stance)
        index = min(int((t - self._plan_time) / self.settings.step + 1e-9),
                    self.settings.horizon - 1)
        if stance != self._plan_stance:
            # the plan for this stance is being solved: meanwhile the current plan's next
            # steps made for this stance serve (its schedule foresaw the switch), if any
            ahead = range(index, min(index + LOOKAHEAD_STEPS + 1, self.settings.horizon))
            index = next((k for k in ahead if self._pending is not None
                          and tuple(plan.stance[k]) == stance), -1)
            if index < 0:
                return None
        key = self._step_key
        if key is None or key[0] is not plan or key[1] != index or key[2] != stance:
            out = np.zeros(3 * self.feet)
            for i, down in enumerate(stance):
                if down and plan.stance[index, i]:
                    out[3 * i:3 * i + 3] = plan.forces[index, i]
            out.setflags(write=False)
            self._step_key, self._step_forces = (plan, index, stance), out
        return self._step_forces.copy()

    def submit_deferred(self) -> None:
        """Build and send the problem that fell due at the latest tick, from the state
        captured then (no-op when none is waiting). Call it once that tick's efforts are
        out, and before the stepper's next update (:meth:`LeggedController.plan
        <wbc.legged.plan.LeggedController.plan>` sends a problem still waiting first). A
        problem the solver refuses (its worker has ended:
        :class:`~wbc.legged.mpc_worker.WorkerError`) stays waiting, so the next call
        raises again."""
        if self._deferred is None:
            return
        *state, updates = self._deferred
        if updates != self.stepper.updates:
            raise RuntimeError("ForcePlanner.submit_deferred: the stepper has moved on since "
                               f"the tick at t = {state[3]:.3f} s the problem fell due at")
        try:
            self.solver.submit(self._problem(*state))
        except WorkerError:
            raise  # (kept waiting: the worker has ended, and every later call says so)
        except Exception as exc:  # noqa: BLE001 - as a failed solve: logged, retried later
            assert self._pending is not None
            computed_at, self._pending, self._deferred = self._pending[0], None, None
            self._failed(computed_at, f"its problem: {type(exc).__name__}: {exc}")
            return
        self._deferred = None

    def _failed(self, computed_at: float, reason: str) -> None:
        """Count and log the failed plan of the tick at ``computed_at`` [s]; the next
        attempt comes a step later."""
        self.failures += 1
        self._retry_time = computed_at + self.settings.step
        logger.log(failure_level(self.failures), "qp_wbc force MPC failed at t = %.3f s "
                   "(%s); next attempt at %.3f s%s", computed_at, reason, self._retry_time,
                   LATER_FAILURES)

    def _ramped(self, plan: MPCPlan, plan_time: float, t: float,
                stance: tuple[bool, ...]) -> np.ndarray:
        """With force ramps, the reference at t from ``plan`` (computed for
        ``plan_time`` [s]): :meth:`_joined`, plus the difference the plan it replaced left
        at its arrival, fading linearly to 0 over the ramp's duration (so a plan's arrival
        makes no foot's reference jump), for the feet down now."""
        out = self._joined(plan, plan_time, t, stance)
        if self._fade is not None:
            offset, since = self._fade
            left = 1.0 - (t - since) / self.force_ramp
            if left <= 0.0:
                self._fade = None
            else:
                for i, down in enumerate(stance):
                    if down:
                        out[3 * i:3 * i + 3] += left * offset[3 * i:3 * i + 3]
        return out

    def _joined(self, plan: MPCPlan, plan_time: float, t: float,
                stance: tuple[bool, ...]) -> np.ndarray:
        """With force ramps: the forces of ``plan`` (computed for ``plan_time`` [s])
        joined linearly in time from the step under t to the next (a piecewise-constant
        reference would make the forces jump at every step's start), each foot's taken as
        0 on a step the plan has it in the air, for the feet down now (``stance``). A
        stance change mid-step (the plan sampled the schedule at the steps' starts)
        changes no foot's reference but the one that switched: a lifted foot's becomes 0,
        the others carry on."""
        out = np.zeros(3 * self.feet)
        progress = (t - plan_time) / self.settings.step
        index = min(int(progress + 1e-9), self.settings.horizon - 1)
        frac = min(max(progress - index, 0.0), 1.0)
        after_index = min(index + 1, self.settings.horizon - 1)
        for i, down in enumerate(stance):
            if not down:
                continue
            before = plan.forces[index, i] if plan.stance[index, i] else 0.0
            after = plan.forces[after_index, i] if plan.stance[after_index, i] else 0.0
            out[3 * i:3 * i + 3] = before + frac * (after - before)
        return out

    def _arrive(self) -> None:
        """Collect the outstanding plan; a successful one replaces the plan in use."""
        assert self._pending is not None
        (computed_at, stance), self._pending = self._pending, None
        start = time.perf_counter()
        plan = self.solver.collect()  # (a WorkerError here: the next due tick raises too)
        self.last_wait_time_s = time.perf_counter() - start
        self.solves += 1
        self.last_solve_time_s = plan.solve_time_s
        self.last_arrival = "ok" if plan.success else plan.status
        if plan.success:
            self._plan, self._plan_time, self._plan_stance = plan, computed_at, stance
            self._retry_time = -np.inf
        else:
            self._failed(computed_at, plan.status)

    def _problem(self, q: np.ndarray, v: np.ndarray, feet_now: list[list[float]], t: float,
                 trunk_reference: TrunkReference, wrench: np.ndarray | None
                 ) -> PlanArguments:
        """The MPC problem at the state (q, v, the feet's positions) of the tick at t
        (:meth:`ConvexMPC.plan`'s arguments), the stepper still at that tick."""
        model, data, s = self.model, self._data, self.settings
        pin.ccrba(model, data, q, v)  # data.Ig: centroidal inertia (world axes), mass
        pin.centerOfMass(model, data, q, v)
        com, com_velocity = data.com[0].copy(), data.vcom[0].copy()
        rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        x0 = np.concatenate([pin.rpy.matrixToRpy(rot), com, rot @ v[3:6], com_velocity])
        offset = com - q[:3]  # the CoM rides with the trunk at its current offset
        n = s.horizon
        # the trunk reference at the start of each step and at the end of the last (n + 1)
        angles, rates, positions, velocities = trunk_reference(t + np.arange(n + 1) * s.step)
        # the measured yaw on the reference's branch (a path may turn past +-pi)
        x0[2] += 2.0 * np.pi * np.round((angles[0, 2] - x0[2]) / (2.0 * np.pi))
        reference = np.hstack([angles[1:], positions[1:] + offset, rates[1:], velocities[1:]])
        stance, feet = self.stepper.horizon(None, t, n, s.step, feet_now)
        # feet relative to the CoM as it will be when each step starts, from where it is now
        com_path = positions[:-1] + offset
        com_path += com - com_path[0]
        ground = self.stepper.ground  # each foot's forces in the ground's axes under it
        frames = None if ground is None else ground.frame(feet[..., 0], feet[..., 1])
        caps = None
        if self.force_ramp > 0.0:  # the feet's normal-force caps, as the QP will have them
            caps = self.stepper.horizon_ramp(t, n, s.step, self.force_ramp) \
                * (9.81 * float(data.Ig.mass))
        return (x0, reference, feet - com_path[:, None, :], stance, float(data.Ig.mass),
                data.Ig.inertia.copy(), wrench, float(angles[0, 2]), frames, caps)

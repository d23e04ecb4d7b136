"""The stance forces of a walking ``qp_wbc`` planned by the convex MPC.

:class:`ForcePlanner` runs :class:`~wbc.mpc.ConvexMPC` every ``step`` seconds (and at once
when the stance pattern no longer matches the plan) on the controller's model:

* the body is the whole robot: its total mass, its centroidal inertia (world axes) and its
  centre of mass at the measured state (Pinocchio's ``ccrba`` and ``centerOfMass`` on a
  ``Data`` of its own, so the tick's kinematics pass is left alone);
* the state is the trunk's roll, pitch and yaw, the CoM position and velocity and the
  trunk's angular velocity (world frame);
* the reference is the trunk reference of ``qp_wbc`` along the horizon (start pose, the
  gait's drift along x, the trunk sway), carried by the CoM;
* the schedule and the foot positions over the horizon come from the gait
  (:meth:`~wbc.qp.stepping.Stepper.horizon`);
* an extra wrench on the body (the trunk's L1 estimate of what the model misses) enters
  the prediction as a known disturbance.

The plan's forces of the current step are the whole-body QP's force reference
``f_ref``; its force task then weighs ``tracking_weight``. A failed solve keeps the last
good plan (counted in :attr:`ForcePlanner.failures`); without one the caller's least-norm
split stands in.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from wbc.mpc import ConvexMPC, MPCPlan, MPCSettings
from wbc.qp.contacts import PointContact
from wbc.qp.stepping import Stepper

TrunkReference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""t [s] -> (roll, pitch, yaw [rad], CoM displacement from the start [m], CoM velocity
[m/s]), world frame."""


class ForcePlanner:
    """The MPC's force reference for ``qp_wbc`` (see the module docstring).

    Args:
        settings: ``[gait.mpc]``.
        model: the controller's Pinocchio model (free-flyer root).
        contacts: the QP's point contacts, in the stepper's foot order.
        stepper: the gait state of the run.
    """

    def __init__(self, settings: MPCSettings, model: pin.Model,
                 contacts: list[PointContact], stepper: Stepper) -> None:
        first = contacts[0]
        self.settings, self.model, self.contacts, self.stepper = (settings, model, contacts,
                                                                   stepper)
        self.mpc = ConvexMPC(settings, len(contacts), first.friction,
                             first.min_normal_force, first.max_normal_force)
        self._data = model.createData()
        self._plan: MPCPlan | None = None
        self._plan_time = -np.inf
        self._com0: np.ndarray | None = None
        self.solves = 0
        """MPC solves of the run."""
        self.failures = 0
        """Solves that failed (the previous plan was kept)."""
        self.last_solve_time_s = 0.0
        """Wall time of the latest solve [s] (0 on ticks that did not replan)."""

    @property
    def plan(self) -> MPCPlan | None:
        """The plan in use."""
        return self._plan

    def forces(self, kin, t: float, trunk_reference: TrunkReference,
               wrench: np.ndarray | None = None) -> np.ndarray | None:
        """This tick's force reference (3 nc,) [N, world] for the active contacts (zero
        for the others), or None when no plan exists yet."""
        step = self.settings.step
        self.last_solve_time_s = 0.0
        due = self._plan is None or t - self._plan_time >= step - 1e-9
        if not due:
            index = self._index(t)
            planned = self._plan.stance[index]
            due = any(bool(c.active) != bool(planned[c.index]) for c in self.contacts)
        if due:
            self._replan(kin, t, trunk_reference, wrench)
        if self._plan is None:
            return None
        out = np.zeros(3 * len(self.contacts))
        forces = self._plan.forces[self._index(t)]
        for c in self.contacts:
            if c.active:
                out[3 * c.index:3 * c.index + 3] = forces[c.index]
        return out

    def _index(self, t: float) -> int:
        return min(int((t - self._plan_time) / self.settings.step + 1e-9),
                   self.settings.horizon - 1)

    def _replan(self, kin, t: float, trunk_reference: TrunkReference,
                wrench: np.ndarray | None) -> None:
        model, data, s = self.model, self._data, self.settings
        q, v = kin.q, kin.v
        pin.ccrba(model, data, q, v)  # data.Ig: centroidal inertia (world axes), mass
        pin.centerOfMass(model, data, q, v)
        com, com_velocity = data.com[0].copy(), data.vcom[0].copy()
        if self._com0 is None:
            self._com0 = com.copy()
        rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        x0 = np.concatenate([pin.rpy.matrixToRpy(rot), com, rot @ v[3:6], com_velocity])
        n = s.horizon
        times = t + (np.arange(n) + 1.0) * s.step
        reference = np.zeros((n, 12))
        for k, tk in enumerate(times):
            angles, displacement, velocity = trunk_reference(tk)
            reference[k, 0:3] = angles
            reference[k, 3:6] = self._com0 + displacement
            reference[k, 9:12] = velocity
        stance, feet = self.stepper.horizon(kin, t, n, s.step)
        # feet relative to the CoM as it will be: the reference's motion from now on
        _, now_displacement, _ = trunk_reference(t)
        mids = t + (np.arange(n) + 0.5) * s.step
        com_path = np.array([com + trunk_reference(tm)[1] - now_displacement for tm in mids])
        relative = feet - com_path[:, None, :]
        plan = self.mpc.plan(x0, reference, relative, stance, float(data.Ig.mass),
                             data.Ig.inertia.copy(), wrench)
        self.solves += 1
        self.last_solve_time_s = plan.solve_time_s
        if plan.success:
            self._plan, self._plan_time = plan, t
        else:
            self.failures += 1
            if self._plan is not None and t - self._plan_time >= s.horizon * s.step:
                self._plan = None  # the old plan has run out

"""The legged layer's tick: state in, a typed :class:`LeggedPlan` out.

:class:`LeggedController` owns everything a legged robot needs beyond the whole-body QP:
the gait's stepper (stance set, swing trajectories, footholds), the trunk reference and its
PD or L1 loop, and the force planner (the convex MPC). Each tick it reads the controller
model's kinematics and returns what the whole-body QP must realize:

    state -> kinematics -> tool L1 -> **legged plan** -> whole-body QP -> efforts

The whole-body QP consumes the plan (switches its contacts to ``stance``, tracks the swing
accelerations and the trunk's, regularizes the forces towards ``force_reference``) and
knows nothing of gaits; after the solve, :meth:`LeggedController.observe` tells the trunk's
L1 loop the accelerations the solution commits to (no wind-up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.extension import extension
from robots.terrain import Ground, shaped
from wbc.legged.force_plan import ForcePlanner
from wbc.legged.gait_plan import GaitPlan
from wbc.legged.stepping import Stepper
from wbc.legged.terrain_follow import SwayOnTerrain, TerrainFollow
from wbc.legged.trunk import TrunkSway, TrunkTracker, trunk_acceleration, trunk_pose
from wbc.legged.trunk_loop import TrunkL1, TrunkLoopGains


@dataclass(slots=True)
class LeggedPlan:
    """What the legged layer asks of the whole-body QP at one tick.

    Attributes:
        stance: which feet are on the ground (nf,) bool, in the robot's foot order.
        swing_acceleration: {foot index: desired foot acceleration (3,) [m/s^2, world]}
            for the swing feet.
        trunk_acceleration: desired free-flyer acceleration (6,), base frame, Pinocchio's
            (linear, angular) spatial convention [m/s^2, rad/s^2].
        force_reference: planned stance forces (3 nf,) [N, world] (zero for swing feet),
            or None when no plan fits the stance (the QP then splits the trunk's wrench).
        trunk_pose: the measured world pose of the trunk this tick.
        contact_frames: the ground's contact frame under each foot (nf, 3, 3) (columns
            t1, t2, n, world axes), or None on flat ground (the world's axes).
        trunk_reference: on shaped ground, the trunk's reference pose this tick
            [x, y, z (m), roll, pitch, yaw (rad)] (the run logs it for its metrics);
            None on flat ground.
        force_upper: with force ramps (``gait.force_ramp``), the caps on each foot's
            force (3 nf,) [N] in its contact axes: the normal entry s m g
            (:meth:`~wbc.legged.stepping.Stepper.ramp`), the tangential ones unbounded;
            None without ramps.
    """

    stance: np.ndarray
    swing_acceleration: dict[int, np.ndarray]
    trunk_acceleration: np.ndarray
    force_reference: np.ndarray | None
    trunk_pose: pin.SE3
    contact_frames: np.ndarray | None = None
    trunk_reference: np.ndarray | None = None
    force_upper: np.ndarray | None = None


@dataclass(frozen=True)
class ForceCone:
    """A stance foot's force limits as the force planner sees them.

    Attributes:
        pyramid: ``pyramid @ f <= 0`` (rows, 3) [-], world frame.
        lower, upper: bounds of the force (3,) in stance [N].
    """

    pyramid: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


class LeggedController:
    """The per-tick legged layer of one run (see the module docstring).

    Args:
        model: the controller's Pinocchio model (free-flyer root).
        feet: the contact frames, in the gait's foot order (FL, FR, RL, RR).
        gait: how the feet step (None or a stand: every foot down).
        sway: the trunk's sway about its start pose.
        trunk_kp, trunk_kd: the trunk PD [1/s^2, 1/s].
        trunk_loop: the trunk's L1 loop (``adaptive`` true), or None for the PD.
        control_period: dt [s] (the loop's discretization).
        cone: a stance foot's force limits (for the force planner).
        compiled: the trunk PD's compiled call where the extension has it
            (:class:`~wbc.legged.trunk.TrunkTracker`); False keeps numpy.
        ground: the ground's shape (None or flat: z = 0). On shaped ground the footholds
            land on it, the trunk's reference follows it
            (:mod:`wbc.legged.terrain_follow`), and each foot's forces, friction cone and
            the MPC's are in the ground's contact frame under it.
    """

    def __init__(self, model: pin.Model, feet: tuple[str, ...], gait: GaitPlan | None,
                 sway: TrunkSway, trunk_kp: float, trunk_kd: float,
                 trunk_loop: TrunkLoopGains | None, control_period: float,
                 cone: ForceCone, compiled: bool = True, ground: Ground | None = None
                 ) -> None:
        self.model, self.feet = model, tuple(feet)
        self.ground = shaped(ground)
        self._foot_ids: tuple[int, ...] | None = None  # (on shaped ground, at the first tick)
        self._weight = 9.81 * float(sum(inertia.mass for inertia in model.inertias))
        """m g of the controller's model [N]: a ramping foot's cap at s = 1."""
        self.gait = gait if gait is not None and gait.walking else None
        self.sway, self.trunk_kp, self.trunk_kd = sway, trunk_kp, trunk_kd
        self.trunk_loop = trunk_loop if trunk_loop is not None and trunk_loop.adaptive else None
        self.control_period = float(control_period)
        self.compiled = compiled
        self.stepper = Stepper(self.gait, self.feet, self.ground, compiled) \
            if self.gait is not None and feet else None
        planned = self.gait is not None and self.gait.mpc.enabled
        self.force_planner = (ForcePlanner(self.gait.mpc, model, len(self.feet), cone.pyramid,
                                           (cone.lower, cone.upper), self.stepper,
                                           self.control_period)
                              if planned and self.stepper is not None else None)
        if self.force_planner is not None:  # sent by after_tick, or first thing next tick
            self.force_planner.defer_submission = True
        self.tracker: TrunkTracker | None = None
        """The trunk reference and its PD of the current run (built at its first tick)."""
        self.trunk_l1: TrunkL1 | None = None
        """The trunk's L1 loop of the current run (built at its first tick)."""
        self._q: np.ndarray | None = None
        """This tick's q (the trunk loop's feedback reads the trunk pose from it)."""
        self._compiled_acceleration = compiled and hasattr(extension(), "trunk_acceleration")
        """Use the extension's :func:`~wbc.legged.trunk.trunk_acceleration` (from q, v, a)."""
        self._all_down = np.ones(len(self.feet), dtype=bool)
        self._all_down.setflags(write=False)

    def plan(self, kin, mass_matrix: np.ndarray) -> LeggedPlan:
        """This tick's plan from the controller model's kinematics ``kin`` (at the measured
        q, v, t) and its mass matrix (the trunk loop's inertias, on the first tick)."""
        q, v, t = kin.q, kin.v, kin.t
        if self.force_planner is not None:  # a problem the latest tick left unsent
            self.force_planner.submit_deferred()
        pose = trunk_pose(q)
        self._q = q
        if self.tracker is None:  # the run's first tick: the start pose is the reference
            if self.trunk_loop is not None:  # composite inertias along z, roll, pitch
                self.trunk_l1 = TrunkL1(np.diag(mass_matrix)[2:5], self.trunk_kp,
                                        self.trunk_kd, self.trunk_loop, self.control_period)
            path, sway = None, self.sway
            if self.stepper is not None:  # the gait's path starts at the trunk's pose
                yaw0 = float(pin.rpy.matrixToRpy(pose.rotation)[2])
                path = self.stepper.place(q[0], q[1], yaw0, q[2])
                if self.ground is not None:
                    sway = SwayOnTerrain(sway, TerrainFollow(
                        self.ground, self.stepper.nominal_feet, _heading_path(path, yaw0)))
            self.tracker = TrunkTracker(pose, sway, self.trunk_kp, self.trunk_kd, path,
                                        self.trunk_l1, self.compiled)
        if self.stepper is not None:
            stance, swing = self.stepper.update(kin, t, q[:2], pose.rotation.dot(v[:3])[:2])
        else:
            stance, swing = self._all_down, {}
        trunk = self.tracker.acceleration(pose, v, t, q)
        forces = None
        if self.force_planner is not None:  # the MPC's forces of this step
            wrench = None
            if self.trunk_l1 is not None:  # the loop's command, as a wrench on the body
                u = self.trunk_l1.wrench
                wrench = -np.array([0.0, 0.0, u[0], u[1], u[2], 0.0])
            forces = self.force_planner.forces(kin, t, stance, self.tracker.references, wrench)
        frames = reference = None
        if self.ground is not None:
            if self._foot_ids is None:
                self._foot_ids = tuple(kin.robot.frame_id(f) for f in self.feet)
            feet = kin.points(self._foot_ids)[0]
            frames = self.ground.frame(feet[:, 0], feet[:, 1])
            rpy, _, position, _ = self.tracker.reference(t)
            reference = np.concatenate([position, rpy])
        caps = None
        if self.stepper is not None and self.gait.force_ramp > 0.0:
            caps = np.full(3 * len(self.feet), np.inf)
            caps[2::3] = np.multiply(self.stepper.ramp(t, self.gait.force_ramp), self._weight)
        return LeggedPlan(stance=np.asarray(stance, bool), swing_acceleration=swing,
                          trunk_acceleration=trunk, force_reference=forces, trunk_pose=pose,
                          contact_frames=frames, trunk_reference=reference, force_upper=caps)

    def after_tick(self) -> None:
        """Work the next ticks need and this one's efforts do not, once they are out: the
        force MPC's problem, if one fell due (:meth:`ForcePlanner.submit_deferred
        <wbc.legged.force_plan.ForcePlanner.submit_deferred>`)."""
        if self.force_planner is not None:
            self.force_planner.submit_deferred()

    def observe(self, v: np.ndarray, a: np.ndarray) -> None:
        """Tell the trunk's L1 loop the generalized accelerations ``a`` the whole-body
        solution commits to at this tick's velocity ``v`` (no wind-up)."""
        if self.trunk_l1 is not None and self._q is not None and np.isfinite(a).all():
            if self._compiled_acceleration:  # (the same formula, in one call)
                realized = extension().trunk_acceleration(np.ascontiguousarray(self._q),
                                                          np.ascontiguousarray(v), a)
            else:
                realized = trunk_acceleration(trunk_pose(self._q).rotation, v, a)
            self.trunk_l1.observe(realized)


def _heading_path(path, yaw0: float):
    """t -> (x, y [m], heading [rad]) of a placed path that starts at heading yaw0."""
    def at(t: float) -> tuple[float, float, float]:
        x, y, _, _, _, _, turn, _, _ = path.planar(t)
        return x, y, yaw0 + turn
    return at

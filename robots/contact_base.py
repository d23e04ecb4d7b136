"""What both contact plants share: their report, their protocol, their contact log and
the base class that holds their arguments and clips their efforts.

:mod:`robots.contact_plant` (Pinocchio) and :mod:`robots.mujoco_plant` (MuJoCo) build on
:class:`ContactPlantBase` and report a :class:`ContactReport`; a control loop sees either
as a :class:`ContactPlantProtocol`. Units: SI; forces on the robot, world frame unless a
field says the ground's axes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pinocchio as pin

from robots.plant import PlantState
from robots.robot import frame_index
from robots.terrain import Ground, shaped

PushForce = Callable[[float], np.ndarray]
"""World-frame force [N] (3,) on the trunk (root joint origin) at time t [s]."""
CONTACT_FORCE_THRESHOLD = 1e-3
"""Normal force [N] above which a contact counts as established."""


@dataclass(frozen=True)
class ContactReport:
    """Per-contact state after the last internal time step (n = number of contacts).

    Attributes:
        t: time [s].
        names: contact frame names (n,).
        position: contact point positions (n, 3) [m], world frame, at the start of the
            last internal step.
        force: contact forces (n, 3) [N] on the robot, world frame.
        normal_force: (n,) [N] along the ground's normal, >= 0 (unilateral).
        tangential_force: (n, 2) [N] along the ground's tangent axes t1, t2 (world x and
            y on flat ground).
        in_contact: (n,) normal force above ``CONTACT_FORCE_THRESHOLD``.
        slip: (n,) cumulative tangential motion [m] of the contact material point while
            in contact (integral of |v_t| dt).
        lift_off: (n,) contact had been established and is lost now.
        lift_off_count: (n,) number of contact losses so far.
    """

    t: float
    names: tuple[str, ...]
    position: np.ndarray
    force: np.ndarray
    normal_force: np.ndarray
    tangential_force: np.ndarray
    in_contact: np.ndarray
    slip: np.ndarray
    lift_off: np.ndarray
    lift_off_count: np.ndarray


class ContactPlantProtocol(Protocol):
    """What a contact plant offers a control loop (Pinocchio state conventions)."""

    state: PlantState
    contact_frames: tuple[str, ...]
    last_applied_effort: np.ndarray

    def step(self, tau: np.ndarray, dt: float) -> PlantState:
        """Advance by dt [s] with actuated efforts tau (na,) [N m] held (and clipped)."""
        ...

    def contact_report(self) -> ContactReport:
        """Contact forces and events after the last step."""
        ...


@dataclass
class _ContactLog:
    n: int
    force: np.ndarray = field(init=False)
    normal: np.ndarray = field(init=False)
    tangential: np.ndarray = field(init=False)
    position: np.ndarray = field(init=False)
    in_contact: np.ndarray = field(init=False)
    established: np.ndarray = field(init=False)
    slip: np.ndarray = field(init=False)
    lift_off_count: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.force = np.zeros((self.n, 3))
        self.normal = np.zeros(self.n)
        self.tangential = np.zeros((self.n, 2))
        self.position = np.zeros((self.n, 3))
        self.in_contact = np.zeros(self.n, bool)
        self.established = np.zeros(self.n, bool)
        self.slip = np.zeros(self.n)
        self.lift_off_count = np.zeros(self.n, int)

    def update(self, force: np.ndarray, position: np.ndarray, v_tangent: np.ndarray,
               h: float, frames: np.ndarray | None = None) -> None:
        """Record one internal step: world forces (n, 3) [N], points (n, 3) [m], the
        tangential velocities v_t (n, 2) [m/s] and the ground's contact frames (n, 3, 3)
        (None: flat ground, the world's axes)."""
        local = force if frames is None else np.einsum("nji,nj->ni", frames, force)
        contact = local[:, 2] > CONTACT_FORCE_THRESHOLD
        self.lift_off_count += self.in_contact & ~contact
        self.established |= contact
        speed = np.sqrt(np.add.reduce(v_tangent * v_tangent, axis=1))  # numpy's norm's sum
        self.slip += np.where(contact, h * speed, 0.0)
        self.in_contact = contact
        self.normal = np.maximum(local[:, 2], 0.0)
        self.tangential = np.array(local[:, :2], float)
        self.force = np.array(force, float)
        if frames is None:
            self.force[:, 2] = self.normal
        self.position = np.array(position, float)


class ContactPlantBase:
    """Shared parts of both contact plants: arguments, effort clipping, contact log."""

    def __init__(self, model: pin.Model, contact_frames: Sequence[str], q0: np.ndarray,
                 v0: np.ndarray | None, mu: float, effort_limit: np.ndarray | None,
                 actuated: np.ndarray | None, push: PushForce | None, timestep: float,
                 foot_radius: float, ground: Ground | None = None) -> None:
        if not mu >= 0.0:
            raise ValueError(f"mu must be >= 0, got {mu!r}")
        if not timestep > 0.0:
            raise ValueError(f"timestep must be > 0, got {timestep!r}")
        self.model = model
        self.contact_frames = tuple(contact_frames)
        self.frame_ids = [frame_index(model, f, "contact frame") for f in self.contact_frames]
        self.mu = float(mu)
        self.actuated = np.arange(6, model.nv) if actuated is None else np.asarray(actuated)
        limit = model.effortLimit[self.actuated] if effort_limit is None else effort_limit
        self.effort_limit = np.asarray(limit, float).copy()
        if self.effort_limit.shape != self.actuated.shape:
            raise ValueError(f"effort_limit has shape {self.effort_limit.shape}, "
                             f"expected {self.actuated.shape}")
        self.push = push
        self.timestep = float(timestep)
        self.foot_radius = float(foot_radius)
        self.ground = shaped(ground)
        """The ground's shape (None: the plane z = 0)."""
        v0 = np.zeros(model.nv) if v0 is None else np.asarray(v0, float).copy()
        self.state = PlantState(np.asarray(q0, float).copy(), v0, 0.0)
        self.last_applied_effort = np.zeros(self.actuated.size)
        self._log = _ContactLog(len(self.contact_frames))
        self.mass = float(sum(i.mass for i in model.inertias))

    def _substeps(self, dt: float) -> int:
        n = int(round(dt / self.timestep))
        if n < 1 or abs(n * self.timestep - dt) > 1e-9 * max(dt, 1e-12):
            raise ValueError(f"dt={dt!r} s is not a multiple of timestep={self.timestep!r} s")
        return n

    def _clip(self, tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, float)
        if tau.shape != self.effort_limit.shape:
            raise ValueError(f"tau has shape {tau.shape}, expected {self.effort_limit.shape}")
        self.last_applied_effort = np.clip(tau, -self.effort_limit, self.effort_limit)
        return self.last_applied_effort

    def contact_report(self) -> ContactReport:
        """Contact forces, positions and events after the last internal step."""
        log = self._log
        return ContactReport(
            t=self.state.t, names=self.contact_frames, position=log.position.copy(),
            force=log.force.copy(), normal_force=log.normal.copy(),
            tangential_force=log.tangential.copy(), in_contact=log.in_contact.copy(),
            slip=log.slip.copy(), lift_off=log.established & ~log.in_contact,
            lift_off_count=log.lift_off_count.copy())

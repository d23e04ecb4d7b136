"""The heaviest load a legged robot's legs can carry, from its torque limits and stance.

A foot pressing straight down on flat ground with force f_z [N] needs, from each joint j of
its leg at the configuration q (at rest),

    tau_j = g_j(q) - J_zj(q) f_z,

with g the generalized gravity of the whole robot (its rows for the leg's joints) and J_z
the foot's vertical Jacobian row (world axes). Each joint's limit |tau_j| <= tau_max,j
bounds f_z, and the smallest bound over the leg's joints is the leg's **vertical
capacity** (:func:`leg_capacity`): an exact, closed form per joint. A stance of n feet that
share the weight equally (a trot's diagonal pair, by its symmetry; four feet standing;
three in a crawl) then carries at most

    m_load <= n min_legs(capacity) / g - m_robot

(:func:`load_bound`): a quasi-static bound. It leaves out tangential forces (which could
relieve a joint at the price of the other legs' balance) and the dynamics of a gait
(a trot's stance feet also accelerate the trunk), so a walking robot falls somewhat below
it. Units: N, N m, kg, m/s^2.

A straighter leg needs less knee torque for the same foot force, so the trunk's height
sets the capacity: :func:`strongest_stance` scans the heights the legs reach with their
feet kept where they stand (no leg straighter than :data:`MAX_EXTENSION`) and returns the
one of the largest weakest-leg capacity (``robot.stance_height = "strongest"``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.errors import ConfigError
from robots.robot import Robot
from robots.standing import leg_extension, stance_at_height

MAX_EXTENSION = 0.9
"""The straightest leg a chosen stance may have: its foot's distance from its hip over the
leg's length [-]. The rest leaves a swing room to step ahead (a 0.15 m half step adds 3 %
at 0.6 m) and keeps the knee away from its straight-leg singularity."""
MIN_EXTENSION = 0.5
"""The most crouched leg a chosen stance may have (the same ratio) [-]: lower, the trunk
and knees near the ground and a swing has no room to lift its foot."""
STANCE_STEP = 0.005
"""Spacing of the trunk heights :func:`strongest_stance` tries [m]."""
STANCE_TIE = 0.005
"""Heights whose weakest capacity is within this fraction of the best count as the best;
of those the one nearest the start is chosen (the least change of pose) [-]."""


@dataclass(frozen=True)
class LegCapacity:
    """One leg's vertical capacity at a configuration.

    Attributes:
        foot: the foot's frame name.
        force: the largest vertical force the foot can press with [N].
        joint: the leg joint whose limit sets it.
        joint_torque: that joint's torque at ``force`` [N m] (its limit, signed).
    """

    foot: str
    force: float
    joint: str
    joint_torque: float


@dataclass(frozen=True)
class LoadBound:
    """The heaviest load for a stance of ``feet_down`` feet sharing the weight.

    Attributes:
        feet_down: stance feet [-].
        load: the largest extra mass the stance carries [kg] (negative: not even the
            robot's own weight).
        robot_mass: the model's mass [kg].
        limiting: the leg that sets it (the smallest capacity).
    """

    feet_down: int
    load: float
    robot_mass: float
    limiting: LegCapacity


def leg_capacity(robot: Robot, q: np.ndarray, foot: str) -> LegCapacity:
    """The vertical capacity of the leg ending at frame ``foot`` at configuration ``q``
    (see the module docstring): the leg's joints are the actuated ones supporting the
    foot."""
    return _capacities(robot, q, (foot,))[0]


def weakest_leg(robot: Robot, q: np.ndarray) -> LegCapacity:
    """The leg of the smallest vertical capacity (:func:`leg_capacity`) at ``q``."""
    return min(_capacities(robot, q, tuple(robot.contact_frames)), key=lambda leg: leg.force)


def _capacities(robot: Robot, q: np.ndarray, feet: tuple[str, ...]) -> list[LegCapacity]:
    """:func:`leg_capacity` of each of ``feet``, from one gravity and Jacobian pass."""
    model = robot.model
    data = model.createData()
    gravity = pin.computeGeneralizedGravity(model, data, q)
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    limit = np.full(model.nv, np.inf)
    limit[robot.actuated] = robot.effort_limit
    out = []
    for foot in feet:
        frame = robot.frame_id(foot)
        vertical = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[2]
        best = LegCapacity(foot, np.inf, "", 0.0)
        for joint in model.supports[model.frames[frame].parentJoint][1:]:
            for row in range(model.idx_vs[joint], model.idx_vs[joint] + model.nvs[joint]):
                jz = vertical[row]
                if row not in robot.actuated or abs(jz) < 1e-12 or not np.isfinite(limit[row]):
                    continue
                # tau = g - jz f within [-limit, limit]: the largest f >= 0 it allows
                edge = (gravity[row] + limit[row]) / jz if jz > 0 else \
                    (gravity[row] - limit[row]) / jz
                if edge < best.force:
                    best = LegCapacity(foot, float(edge), model.names[joint],
                                       float(gravity[row] - jz * edge))
        out.append(best)
    return out


def load_bound(robot: Robot, q: np.ndarray, feet_down: int,
               gravity: float = 9.81) -> LoadBound:
    """The heaviest load [kg] a stance of ``feet_down`` of ``robot``'s feet carries at
    ``q`` (equal shares; see the module docstring)."""
    if not robot.contact_frames:
        raise ValueError(f"{robot.name!r} has no feet (robot.contact_frames)")
    if not 1 <= feet_down <= len(robot.contact_frames):
        raise ValueError(f"feet_down must lie in [1, {len(robot.contact_frames)}], "
                         f"got {feet_down}")
    weakest = weakest_leg(robot, q)
    mass = float(pin.computeTotalMass(robot.model))
    return LoadBound(feet_down, feet_down * weakest.force / gravity - mass, mass, weakest)


@dataclass(frozen=True)
class Stance:
    """A standing configuration and what its legs carry.

    Attributes:
        height: the trunk's world height [m].
        q: the configuration (the feet where they stood).
        weakest: the leg of the smallest vertical capacity there.
        extension: the straightest leg's extension (:func:`robots.standing.leg_extension`)
            [-].
    """

    height: float
    q: np.ndarray
    weakest: LegCapacity
    extension: float


def strongest_stance(robot: Robot, q: np.ndarray,
                     extension: tuple[float, float] = (MIN_EXTENSION, MAX_EXTENSION),
                     step: float = STANCE_STEP) -> Stance:
    """The trunk height of the largest weakest-leg capacity (so the largest
    :func:`load_bound` for any number of stance feet), with each foot kept where it stands
    in ``q`` and every leg's extension within ``extension`` (the least and the largest):
    heights every ``step`` [m] up and down from ``q``'s, each leg's joints by inverse
    kinematics (warm-started from the neighbouring height), until the legs do not reach or
    leave that range. Heights within :data:`STANCE_TIE` of the best capacity tie; the one
    nearest ``q``'s is chosen."""
    lowest, highest = extension
    start = _stance(robot, q, float(q[2]))
    if not lowest <= start.extension <= highest:
        raise ConfigError("robot.stance_height", "strongest", f"starts from a leg "
                          f"{start.extension:.3f} of its length from its hip, outside "
                          f"[{lowest}, {highest}]: start from a bent stance")
    found = [start]
    for direction in (1.0, -1.0):
        previous = start
        while True:
            height = previous.height + direction * step
            try:
                moved = stance_at_height(robot, previous.q, height)
            except ConfigError:
                break
            stance = _stance(robot, moved, height)
            if not lowest <= stance.extension <= highest or stance.weakest.force <= 0.0:
                break
            found.append(stance)
            previous = stance
    best = max(stance.weakest.force for stance in found)
    tied = [stance for stance in found if stance.weakest.force >= (1.0 - STANCE_TIE) * best]
    return min(tied, key=lambda stance: abs(stance.height - start.height))


def _stance(robot: Robot, q: np.ndarray, height: float) -> Stance:
    return Stance(height, q, weakest_leg(robot, q), leg_extension(robot, q))

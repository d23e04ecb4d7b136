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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.robot import Robot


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
    legs = _capacities(robot, q, tuple(robot.contact_frames))
    weakest = min(legs, key=lambda leg: leg.force)
    mass = float(pin.computeTotalMass(robot.model))
    return LoadBound(feet_down, feet_down * weakest.force / gravity - mass, mass, weakest)

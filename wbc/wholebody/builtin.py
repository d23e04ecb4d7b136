"""``qp_wbc``'s own terms: the feet as point contacts (or flat soles), and the tool, trunk,
posture, effort and swing-foot tasks, added to a
:class:`~wbc.wholebody.formulation.WholeBodyFormulation` by name; and the metric of its
consistent reference's projection."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.robot import Robot
from wbc.wholebody.contacts import Contact, PointContact, SoleContact
from wbc.wholebody.formulation import WholeBodyFormulation
from wbc.wholebody.terms import (
    AccelerationTargetTask,
    EffortTargetTask,
    SwingFootTask,
    ToolAccelerationTask,
    WholeBodyGains,
)

LEG_PROJECTION_WEIGHT = 1e-2
"""Weight of a leg joint's posture target in the projection (arm joints: 1, trunk rows:
trunk_weight / posture_weight)."""


@dataclass
class BuiltinTerms:
    """The built-in terms of one run's formulation (each also there by its name).

    Attributes:
        feet: a :class:`PointContact` per contact frame of the robot, in its order, or
            a :class:`SoleContact` per sole (on four of them) of a robot with soles.
        tool: ``tool``; trunk: ``trunk`` (floating base only, else None); posture:
            ``posture``; effort: ``effort``; swing: one ``swing[foot]`` per foot when the
            robot walks (else empty).
    """

    feet: list[Contact]
    tool: ToolAccelerationTask
    trunk: AccelerationTargetTask | None
    posture: AccelerationTargetTask
    effort: EffortTargetTask
    swing: list[SwingFootTask]


def add_builtin_terms(form: WholeBodyFormulation, robot: Robot, gains: WholeBodyGains,
                      force_weight: float, walking: bool) -> BuiltinTerms:
    """Add ``qp_wbc``'s contacts and tasks to ``form`` (in this order: the feet, ``tool``,
    ``trunk``, ``posture``, ``effort``, the swing feet); ``force_weight``: the feet's force
    regularization [1/N^2]; ``walking``: add the swing-foot tasks."""
    g = gains
    cone = dict(friction=g.friction, min_normal_force=g.min_normal_force,
                max_normal_force=g.max_normal_force, force_weight=force_weight)
    corners = robot.contact_frames
    feet: list[Contact] = (
        [form.add_contact(sole, SoleContact(sole, corners[4 * i:4 * i + 4], **cone))
         for i, sole in enumerate(robot.sole_frames)] if robot.sole_frames else
        [form.add_contact(frame, PointContact(frame, **cone)) for frame in corners])
    tool = form.add_task("tool", ToolAccelerationTask(robot.task_dim), g.tool_weight)
    trunk = (form.add_task("trunk", AccelerationTargetTask(np.arange(6)),
                           trunk_weight(robot, g.trunk_weight))
             if robot.floating_base else None)
    posture = form.add_task("posture", AccelerationTargetTask(robot.actuated),
                            g.posture_weight)
    effort = form.add_task("effort", EffortTargetTask(), g.effort_weight)
    swing = ([form.add_task(f"swing[{c.name}]", SwingFootTask(c), g.swing_weight)
              for c in feet] if walking else [])
    return BuiltinTerms(feet, tool, trunk, posture, effort, swing)


def trunk_weight(robot: Robot, weight: float) -> float | np.ndarray:
    """The trunk task's weight: ``weight`` on its 6 rows, or, with the tool on the trunk
    (:attr:`~robots.robot.Robot.tool_on_trunk`), on its 3 angular rows only (the tool
    task owns the trunk's position; a second target on it would pull against the tool's
    L1 command)."""
    if not robot.tool_on_trunk:
        return weight
    return np.array([0.0, 0.0, 0.0, weight, weight, weight])


def projection_inverse_weight(robot: Robot, gains: WholeBodyGains) -> np.ndarray:
    """W^-1 (nv,) of the consistent reference's projection onto the tool and contact
    constraints, weighted like the tasks so that the trunk keeps its reference and the arm
    does the reaching: the trunk rows trunk_weight / posture_weight, the arm's joints 1,
    a leg's joints :data:`LEG_PROJECTION_WEIGHT` (they follow from the foot and the
    trunk, 3 joints for 3 foot coordinates, so their posture targets never pull the
    trunk)."""
    weight = np.ones(robot.model.nv)
    if robot.floating_base:
        weight[:6] = gains.trunk_weight / max(gains.posture_weight, 1e-12)
        weight[np.setdiff1d(robot.actuated, robot.manipulator)] = LEG_PROJECTION_WEIGHT
    return 1.0 / weight

"""A standing pose for a legged robot that names none: every foot under its hip.

A URDF's zero configuration rarely stands (straight legs, or legs folded under the
trunk). When a scenario gives a free-flying legged robot neither an SRDF keyframe nor
joint positions (``robot.keyframe``, ``robot.start_joints``), :func:`standing_pose` finds
one by inverse kinematics: each foot at :data:`STANDING_HEIGHT_RATIO` of its leg's length
straight below its hip (the joint the leg swings from), along the trunk's z axis, with
the legs' joints within their limits (damped least squares on Pinocchio's frame
Jacobians, from the middle of each joint's range, else with the knees bent either way).
:mod:`robots.urdf` then settles the robot onto the ground.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robots.errors import ConfigError
from robots.robot import Robot

STANDING_HEIGHT_RATIO = 0.65
"""The foot's depth below its hip as a fraction of the leg's length (the sum of its links
from the hip joint to the foot) [-]."""
IK_TOLERANCE = 1e-3
"""Largest distance of a foot from its target in an accepted pose [m]."""
_DAMPING = 1e-3
_ITERATIONS = 300
_TARGET_UPDATES = 20
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def standing_pose(robot: Robot, q: np.ndarray) -> np.ndarray:
    """``q`` with every leg's joints set so its foot stands under its hip (see the module
    docstring); the trunk's pose and the other joints are kept. Raises ConfigError
    (``robot.keyframe``) when no such pose is found within :data:`IK_TOLERANCE`."""
    model = robot.model
    q = np.asarray(q, float).copy()
    legs = [_leg(model, foot) for foot in robot.contact_frame_ids]
    rows = np.array([model.idx_qs[j] for leg in legs for j in leg], dtype=int)
    lower = np.asarray(model.lowerPositionLimit)[rows]
    upper = np.asarray(model.upperPositionLimit)[rows]
    finite = np.isfinite(lower) & np.isfinite(upper)
    q[rows] = np.where(finite, 0.5 * (lower + upper), q[rows])
    knees = np.array([model.idx_qs[leg[-1]] for leg in legs], dtype=int)
    miss = np.inf
    for bend in (0.0, KNEE_BEND, -KNEE_BEND):  # a straight knee cannot start bending
        found = q.copy()
        found[knees] += bend
        found[rows] = np.clip(found[rows], lower, upper)
        target = _targets(robot, found, legs)
        for _ in range(_TARGET_UPDATES):  # an abduction moves the hip: aim again
            found, distance = _solve(robot, found, target, rows, lower, upper)
            moved = _targets(robot, found, legs)
            shift, target = float(np.abs(moved - target).max()), moved
            if shift < 1e-7:
                break
        miss = min(miss, max(distance, shift))
        if max(distance, shift) <= IK_TOLERANCE:
            return found
    raise ConfigError("robot.keyframe", None, "is absent, and no standing pose was found "
                      f"with the feet under the hips (a foot stays {1e3 * miss:.1f} mm from "
                      "it within the joint limits): give robot.keyframe (an SRDF "
                      "group_state) or robot.start_joints")


def stance_at_height(robot: Robot, q: np.ndarray, height: float,
                     key: str = "robot.stance_height") -> np.ndarray:
    """``q`` of a standing robot with its trunk at world height ``height`` [m] (its x, y
    and orientation kept) and every leg's joints set so each foot stays where it is in
    ``q``; the other joints are kept. Raises ConfigError (``key``) when the legs cannot
    reach their feet from there within :data:`IK_TOLERANCE` and their joint limits."""
    model = robot.model
    legs = [_leg(model, foot) for foot in robot.contact_frame_ids]
    rows = np.array([model.idx_qs[j] for leg in legs for j in leg], dtype=int)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    feet = np.concatenate([data.oMf[f].translation for f in robot.contact_frame_ids])
    moved = np.asarray(q, float).copy()
    moved[2] = height
    moved, distance = _solve(robot, moved, feet, rows, np.asarray(model.lowerPositionLimit)[rows],
                             np.asarray(model.upperPositionLimit)[rows])
    if distance > IK_TOLERANCE:
        raise ConfigError(key, height, f"is out of the legs' reach: with the trunk at "
                          f"{height:g} m a foot stays {1e3 * distance:.1f} mm from where it "
                          "stands (within the joint limits)")
    return moved


def leg_extension(robot: Robot, q: np.ndarray) -> float:
    """How straight the straightest leg is at ``q``: its foot's distance from its hip
    (:func:`_hip`) over the leg's length (:func:`_length`) [-], 1 for a straight leg."""
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, q)
    out = 0.0
    for foot in robot.contact_frame_ids:
        leg = _leg(model, foot)
        reach = float(np.linalg.norm(data.oMf[foot].translation
                                     - data.oMi[_hip(leg)].translation))
        out = max(out, reach / _length(model, foot, leg))
    return out


def _hip(leg: list[int]) -> int:
    """The joint ``leg`` swings from: its second on legs of three or more joints (after
    the abduction joint), else its first."""
    return leg[1] if len(leg) >= 3 else leg[0]


def _length(model: pin.Model, foot: int, leg: list[int]) -> float:
    """The length of ``leg`` from its hip (:func:`_hip`) to ``foot`` [m]: the sum of its
    links' lengths."""
    below = leg[leg.index(_hip(leg)) + 1:]
    return (sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in below)
            + float(np.linalg.norm(model.frames[foot].placement.translation)))


KNEE_BEND = 0.6
"""The bend [rad] added to each leg's last joint when the IK from the middle of the joint
ranges does not converge (tried both ways)."""


def _targets(robot: Robot, q: np.ndarray, legs: list[list[int]]) -> np.ndarray:
    """Each foot's target (stacked, world axes): its hip (:func:`_hip`) minus its depth
    along the trunk's z axis."""
    model, data = robot.model, robot.model.createData()
    pin.forwardKinematics(model, data, q)
    down = data.oMi[1].rotation[:, 2]
    targets = []
    for foot, leg in zip(robot.contact_frame_ids, legs, strict=True):
        targets.append(data.oMi[_hip(leg)].translation
                       - STANDING_HEIGHT_RATIO * _length(model, foot, leg) * down)
    return np.concatenate(targets)


def _solve(robot: Robot, q: np.ndarray, target: np.ndarray, rows: np.ndarray,
           lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, float]:
    """Damped least squares on the legs' joints from ``q``: the pose and its largest foot
    distance from the target [m]."""
    model, data = robot.model, robot.model.createData()
    columns = rows - (model.nq - model.nv)  # one-coordinate joints after the free flyer
    feet = robot.contact_frame_ids
    q = q.copy()
    for _ in range(_ITERATIONS):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        error = target - np.concatenate([data.oMf[f].translation for f in feet])
        if np.abs(error).max() < 1e-9:
            break
        pin.computeJointJacobians(model, data, q)
        jac = np.vstack([pin.getFrameJacobian(model, data, f, _LWA)[:3, columns] for f in feet])
        step = jac.T.dot(np.linalg.solve(jac.dot(jac.T) + _DAMPING * np.eye(len(error)), error))
        q[rows] = np.clip(q[rows] + step, lower, upper)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    error = target - np.concatenate([data.oMf[f].translation for f in feet])
    return q, float(np.linalg.norm(error.reshape(-1, 3), axis=1).max())


def _leg(model: pin.Model, foot: int) -> list[int]:
    """The joints between the trunk and ``foot``, hip first (each of one coordinate)."""
    leg = [int(j) for j in model.supports[model.frames[foot].parentJoint] if j > 1]
    if not leg or any(model.nqs[j] != 1 or model.nvs[j] != 1 for j in leg):
        raise ConfigError("robot.keyframe", None, f"is absent, and the leg of "
                          f"{model.frames[foot].name!r} is not a chain of revolute or "
                          "prismatic joints below the trunk: give robot.keyframe or "
                          "robot.start_joints")
    return leg



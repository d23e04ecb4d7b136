"""A robot's start configuration from the scenario file: a free flyer's trunk pose and
joint positions by name, over the SRDF keyframe or the neutral configuration
(:func:`start_pose`; :mod:`robots.urdf` settles a legged robot onto the ground after)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from robots.errors import ConfigError, close_matches


def start_pose(model: pin.Model, q: np.ndarray, trunk: tuple[float, ...] | None,
               joints: tuple[tuple[str, float], ...], root_joint: str,
               root_name: str) -> np.ndarray:
    """``q`` with a free flyer's pose ``trunk`` = (x, y, z, roll, pitch, yaw) [m, rad]
    and the ``joints``' positions by name [rad, m] (``robot.start_trunk``,
    ``robot.start_joints``).

    Args:
        model: the URDF's model on its root joint ``root_name`` of kind ``root_joint``
            (``"free_flyer"``, ``"fixed"``, ...), nothing locked.
        q: the configuration they replace entries of (the keyframe, or neutral).

    Raises ConfigError naming the key: an unknown joint, a joint of more than one
    coordinate, a position outside the URDF's limits, a trunk pose without a free flyer.
    A continuous joint (cos, sin) takes its angle."""
    q = q.copy()
    if trunk is not None:
        if root_joint != "free_flyer":
            raise ConfigError("robot.start_trunk", list(trunk),
                              "is a floating base's pose: it needs robot.root_joint = "
                              f"'free_flyer' (it is {root_joint!r})")
        x, y, z, roll, pitch, yaw = trunk
        q[:3] = (x, y, z)
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(roll, pitch, yaw)).coeffs()
    names = list(model.names)[1:]
    for name, value in joints:
        key = f"robot.start_joints.{name}"
        if name == root_name and root_joint != "fixed":
            raise ConfigError(key, value, "is the root joint l1wbc mounts the URDF on: give "
                              "a floating base's pose as robot.start_trunk")
        if name not in names:
            raise ConfigError(key, value, "is not a joint of the URDF"
                              + close_matches(name, names))
        jid = model.getJointId(name)
        iq, nq = model.idx_qs[jid], model.nqs[jid]
        if nq == 2 and model.nvs[jid] == 1:  # continuous: (cos, sin) of the angle
            q[iq:iq + 2] = (math.cos(value), math.sin(value))
            continue
        if nq != 1:
            raise ConfigError(key, value, f"is a joint of {nq} coordinates: start_joints "
                              "takes joints of one (revolute, prismatic, continuous)")
        lower, upper = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        if not lower - 1e-12 <= value <= upper + 1e-12:
            raise ConfigError(key, value, f"is outside the URDF's position limits "
                              f"[{lower:g}, {upper:g}]")
        q[iq] = value
    return q

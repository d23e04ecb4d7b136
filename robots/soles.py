"""Flat soles as four corner point contacts.

A biped or humanoid stands on two flat feet, not on two points: two points span a line,
about which it would tip. ``robot.sole = [length, width]`` [m] makes every contact frame
the centre of a rectangular sole, ``length`` along the frame's x axis and ``width`` along
its y axis, in the frame's x-y plane (its z axis the sole's normal, as Talos'
``left_sole_link``). Each sole stands on four point contacts at its corners, added to the
Pinocchio model as ``OP_FRAME`` frames named ``<frame>_front_left``, ``<frame>_front_right``,
``<frame>_rear_left`` and ``<frame>_rear_right`` (in that order), fixed to the sole's
joint.

Four point contacts with Coulomb cones at a rectangle's corners carry exactly the
wrenches a rigid rectangular sole does under the usual conditions (TSID's ``Contact6d``
builds its cone from the same four corner forces): the normal force, friction within the
cone, and a centre of pressure anywhere inside the sole. So the plants and the
support-polygon check take a sole as four feet: the Pinocchio plant through these frames,
MuJoCo through a massless body at each corner
(:func:`robots.mujoco_plant.build_mujoco_model`). The whole-body QP takes the four corner
forces too, but holds the sole by its 6 rigid-body motion rows, not the corners' 12
dependent ones (:class:`wbc.wholebody.contacts.SoleContact`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from robots.errors import ConfigError

CORNERS = (("front_left", 1.0, 1.0), ("front_right", 1.0, -1.0),
           ("rear_left", -1.0, 1.0), ("rear_right", -1.0, -1.0))
"""Each corner's name suffix and its (x, y) signs in the sole's frame."""


def corner_names(sole_frame: str) -> tuple[str, ...]:
    """The four corner frames' names of the sole centred on ``sole_frame``."""
    return tuple(f"{sole_frame}_{suffix}" for suffix, _, _ in CORNERS)


def add_sole_corners(model: pin.Model, frames: Sequence[str],
                     size: Sequence[float]) -> tuple[str, ...]:
    """Add the corner frames of a ``size`` = (length, width) [m] sole centred on each of
    ``frames`` to ``model`` (see the module docstring); return their names, the four of
    each sole together in ``frames``' order. Raises ConfigError (``robot.sole``) for a
    corner name the model already has."""
    length, width = (float(x) for x in size)
    added: list[str] = []
    for frame in frames:
        sole = model.frames[model.getFrameId(frame)]
        for (_, sx, sy), name in zip(CORNERS, corner_names(frame), strict=True):
            if model.existFrame(name):
                raise ConfigError("robot.sole", list(size), f"would add the corner frame "
                                  f"{name!r}, which the URDF already has")
            offset = pin.SE3(np.eye(3), np.array([0.5 * sx * length, 0.5 * sy * width, 0.0]))
            model.addFrame(pin.Frame(name, sole.parentJoint, model.getFrameId(frame),
                                     sole.placement * offset, pin.FrameType.OP_FRAME))
            added.append(name)
    return tuple(added)


def offset_in_parent(model: pin.Model, frame: str) -> tuple[str, np.ndarray]:
    """For an ``OP_FRAME`` ``frame`` (a sole's corner), the name of the body frame it hangs
    from and its position in that body's frame [m]: where MuJoCo, which knows the URDF's
    links only, puts a massless body standing in for it."""
    fid = model.getFrameId(frame)
    parent = fid
    while model.frames[parent].type != pin.FrameType.BODY:
        parent = model.frames[parent].parentFrame
    relative = model.frames[parent].placement.actInv(model.frames[fid].placement)
    return model.frames[parent].name, np.array(relative.translation)

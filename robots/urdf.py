"""Robots from URDF: a root joint, locked joints, a tool point carrying an object, a keyframe.

:class:`UrdfRobotSpec` describes the robot; :func:`build_urdf_robot` turns it into a
:class:`~robots.robot.Robot` and its start configuration. Everything kinematic and
dynamic then comes from the Pinocchio model built here:

* the URDF (a path, or a path inside example-robot-data's ``robots/`` folder);
* a root joint: ``fixed`` (bolted to the world), ``prismatic_x`` (a rail along world x
  carrying a carriage of ``rail_mass``), ``planar`` or ``free_flyer`` (a legged trunk);
* ``locked_joints`` held rigid at the keyframe (``pin.buildReducedModel``), e.g. the Z1's
  gripper, which no scenario actuates;
* a point-mass object of ``object_mass`` at the tool point (``tool_offset`` in the
  ``tool_frame`` body frame), added as an ``OP_FRAME`` named ``tool``; the plant and
  the controllers build their own robot with their own object mass;
* the SRDF keyframe as the start; for a free flyer, the trunk is lowered (or raised) so
  the lowest contact frame touches the ground z = 0 ("settled").
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from robots.errors import ConfigError, close_matches
from robots.feet import check_distinct_feet, expand_contact_frames
from robots.robot import Robot
from robots.soles import add_sole_corners
from robots.standing import stance_at_height, standing_pose
from robots.start_pose import start_pose
from robots.urdf_checks import check_file_size, check_urdf

ROOT_JOINTS = ("fixed", "prismatic_x", "planar", "free_flyer")
TOOL_FRAME = "tool"
"""Name of the frame added at the tool point (where the object sits)."""
ROOT_JOINT_NAME = "root_joint"


@dataclass(frozen=True)
class UrdfRobotSpec:
    """What to load and how to mount it (lengths in m, masses in kg).

    Attributes:
        name: label of the robot.
        urdf: URDF path; a relative path is looked up inside example-robot-data's
            ``robots/`` folder first, then in the working directory (a scenario file's
            relative paths are made absolute against its folder when it is read).
        srdf: SRDF with the keyframes (same lookup), or None.
        keyframe: SRDF ``group_state`` to start from (None: the neutral configuration).
        root_joint: one of :data:`ROOT_JOINTS`.
        tool_frame: body (or any) frame the tool point is attached to.
        tool_offset: tool point in ``tool_frame`` coordinates [m].
        contact_frames: frames touching the ground (the feet).
        locked_joints: joints held rigid at the keyframe.
        start_joints: (joint, position) pairs replacing the keyframe's [rad, m].
        start_trunk: a free flyer's start pose (x, y, z, roll, pitch, yaw) [m, rad], or
            None for the keyframe's (a legged robot is settled onto the ground from it).
        stance_height: a legged robot's trunk height over the ground [m] once settled,
            the legs' joints moved by inverse kinematics so each foot stays where it
            stands; None keeps the settled pose's.
        task_axes: world axes of the task (0 = x, 1 = y, 2 = z).
        sole: (length, width) [m] of a flat sole centred on each contact frame, which
            then stands on its four corners (:mod:`robots.soles`), or None: point feet.
        rail_mass: mass of the carriage on a ``prismatic_x`` rail [kg].
        rail_effort_limit: |force| limit of the rail actuator [N].
        rail_travel: the rail's position limit +-travel [m].
    """

    name: str
    urdf: str
    srdf: str | None = None
    keyframe: str | None = None
    root_joint: str = "fixed"
    tool_frame: str = ""
    tool_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    contact_frames: tuple[str, ...] = ()
    locked_joints: tuple[str, ...] = ()
    start_joints: tuple[tuple[str, float], ...] = ()
    start_trunk: tuple[float, ...] | None = None
    stance_height: float | None = None
    task_axes: tuple[int, ...] = (0, 1, 2)
    sole: tuple[float, float] | None = None
    rail_mass: float = 5.0
    rail_effort_limit: float = 200.0
    rail_travel: float = 1.0

    @classmethod
    def from_fields(cls, fields: dict[str, Any]) -> UrdfRobotSpec:
        """The spec of ``dataclasses.asdict``'s fields after a trip through JSON (lists
        back to the tuples that keep a spec hashable)."""
        def frozen(value: Any) -> Any:
            return tuple(frozen(v) for v in value) if isinstance(value, list) else value
        return cls(**{k: frozen(v) for k, v in fields.items()})


def example_robot_data_dir() -> Path | None:
    """``.../share/example-robot-data/robots`` of the installed example-robot-data."""
    for entry in sys.path:
        candidate = Path(entry) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if candidate.is_dir():
            return candidate
    return None


def resolve(path: str, key: str) -> Path:
    """An existing file for ``path`` (see :attr:`UrdfRobotSpec.urdf`), or a ConfigError."""
    data = example_robot_data_dir()
    candidates = ([data / path] if data is not None else []) + [Path(path)]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    where = f" (example-robot-data: {data})" if data else " (example-robot-data is not installed)"
    raise ConfigError(key, path, f"no such file{where}")


def _root(kind: str) -> pin.JointModel | None:
    return {"fixed": None, "prismatic_x": pin.JointModelPX(), "planar": pin.JointModelPlanar(),
            "free_flyer": pin.JointModelFreeFlyer()}[kind]


def load_model(spec: UrdfRobotSpec) -> pin.Model:
    """The URDF's Pinocchio model with its root joint (nothing locked, no object)."""
    if spec.root_joint not in ROOT_JOINTS:
        raise ConfigError("robot.root_joint", spec.root_joint, f"must be one of {ROOT_JOINTS}")
    urdf = resolve(spec.urdf, "robot.urdf")
    check_urdf(urdf, "robot.urdf", spec.urdf)  # size, model size, inertials: before Data
    root = _root(spec.root_joint)
    printed: list[str] = []
    try:
        with quiet_stderr(printed):  # urdfdom prints its parse errors: ours says it once
            if root is None:
                model = pin.buildModelFromUrdf(str(urdf))
            else:
                model = pin.buildModelFromUrdf(str(urdf), root, ROOT_JOINT_NAME)
    except Exception as exc:  # noqa: BLE001 - Pinocchio raises bare RuntimeErrors
        raise ConfigError("robot.urdf", spec.urdf, f"is not a loadable URDF: {exc}"
                          + _parser_said(printed)) from None
    errors = _parser_errors(printed)
    if errors:  # urdfdom skipped an element it could not read, and loaded the rest
        raise ConfigError("robot.urdf", spec.urdf, f"is not a valid URDF: the URDF parser "
                          f"reports: {'; '.join(errors)}")
    return model


MAX_PARSER_OUTPUT = 64 << 10
"""At most this much of what the C++ parsers print is kept for a message [bytes]."""


def _parser_errors(printed: list[str]) -> list[str]:
    """The ``Error:`` lines urdfdom printed (without its source-location lines)."""
    lines = " ".join(printed).replace("Error:", "\nError:").splitlines()
    errors = [" ".join(line.removeprefix("Error:").split()) for line in lines
              if line.startswith("Error:")]
    return [re.sub(r"\s*at line \d+ in \S+$", "", e) for e in errors][:3]


def _parser_said(printed: list[str]) -> str:
    """`` (the URDF parser reports: ...)`` when it printed errors, else ``""``."""
    errors = _parser_errors(printed)
    return f" (the URDF parser reports: {'; '.join(errors)})" if errors else ""


@contextlib.contextmanager
def quiet_stderr(printed: list[str] | None = None) -> Iterator[None]:
    """Send file descriptor 2 to a temporary file for the block (restored however it
    ends); what was written there is appended to ``printed`` (up to
    :data:`MAX_PARSER_OUTPUT` bytes) when given, else dropped.

    The C++ parsers under Pinocchio (urdfdom, its XML reader) write their own error lines
    straight to fd 2, and sometimes go on without raising; the caller turns them into
    one message."""
    try:
        saved = os.dup(2)
    except OSError:  # no fd 2 to silence
        yield
        return
    sys.stderr.flush()
    sink = tempfile.TemporaryFile()
    try:
        os.dup2(sink.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        if printed is not None:
            sink.seek(0)
            printed.append(sink.read(MAX_PARSER_OUTPUT).decode("utf-8", "replace"))
        sink.close()


def keyframe(model: pin.Model, spec: UrdfRobotSpec) -> np.ndarray:
    """The start configuration of ``model``: the SRDF keyframe ``spec.keyframe`` (neutral
    if None) with ``spec.start_trunk`` and ``spec.start_joints`` applied."""
    return start_pose(model, _srdf_pose(model, spec), spec.start_trunk, spec.start_joints,
                      spec.root_joint, ROOT_JOINT_NAME)


def _srdf_pose(model: pin.Model, spec: UrdfRobotSpec) -> np.ndarray:
    """The SRDF keyframe ``spec.keyframe`` of ``model`` (neutral if None)."""
    q = pin.neutral(model)
    if spec.keyframe is None:
        return q
    if spec.srdf is None:
        raise ConfigError("robot.keyframe", spec.keyframe, "needs robot.srdf")
    srdf = resolve(spec.srdf, "robot.srdf")
    check_file_size(srdf, "robot.srdf", spec.srdf)
    try:
        with quiet_stderr():
            pin.loadReferenceConfigurations(model, str(srdf), False)
    except Exception as exc:  # noqa: BLE001 - Pinocchio raises bare RuntimeErrors
        raise ConfigError("robot.srdf", spec.srdf, f"is not a loadable SRDF: "
                          f"{' '.join(str(exc).split())}") from None
    names = [entry.key() for entry in model.referenceConfigurations]
    if spec.keyframe not in names:
        raise ConfigError("robot.keyframe", spec.keyframe, f"is not in {srdf.name} "
                          f"(has: {', '.join(names)})" + close_matches(spec.keyframe, names))
    q = np.array(model.referenceConfigurations[spec.keyframe], float)
    if spec.root_joint == "free_flyer" and np.allclose(q[3:7], 0.0):
        q[3:7] = [0.0, 0.0, 0.0, 1.0]
    return q


def _joint_q(model: pin.Model, q: np.ndarray, joint: str) -> np.ndarray:
    jid = model.getJointId(joint)
    return q[model.idx_qs[jid]:model.idx_qs[jid] + model.nqs[jid]]


def _scale_masses(model: pin.Model, scale: float) -> None:
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        model.inertias[i] = pin.Inertia(inertia.mass * scale, inertia.lever,
                                        inertia.inertia * scale)


def build_urdf_robot(spec: UrdfRobotSpec, object_mass: float, mass_scale: float = 1.0,
                     gravity: float = 9.81, effort_limit: np.ndarray | None = None,
                     trunk_load: float = 0.0) -> tuple[Robot, np.ndarray]:
    """The robot of ``spec`` carrying ``object_mass`` at its tool point, and its start q.

    Args:
        spec: what to load.
        object_mass: point mass at the tool point [kg] (>= 0).
        mass_scale: every body's mass and inertia times this (a model error) [-].
        gravity: magnitude of gravity along -z [m/s^2].
        effort_limit: |effort| per actuated joint replacing the URDF's [N, N m], or None.
        trunk_load: a payload rigidly on the root body, at its frame origin [kg] (a load
            the controllers do not know of goes into the plant's model only).
    """
    model = load_model(spec)
    q_full = keyframe(model, spec)
    if spec.locked_joints:
        ids = []
        for joint in spec.locked_joints:
            if not model.existJointName(joint) or joint == model.names[0]:
                raise ConfigError("robot.locked_joints", joint, "is not a joint of the URDF"
                                  + close_matches(joint, list(model.names)[1:]))
            if joint == ROOT_JOINT_NAME and spec.root_joint != "fixed":
                raise ConfigError("robot.locked_joints", joint, "is the root joint l1wbc "
                                  "mounts the URDF on: set robot.root_joint = 'fixed' instead")
            ids.append(model.getJointId(joint))
        reduced = pin.buildReducedModel(model, ids, q_full)
        q0 = np.concatenate([_joint_q(model, q_full, name) for name in reduced.names[1:]])
        model = reduced
    else:
        q0 = q_full
    model.name = spec.name
    if mass_scale != 1.0:
        _scale_masses(model, mass_scale)
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    if spec.root_joint == "prismatic_x":
        _mount_rail(model, spec)
    _attach_tool(model, spec, object_mass)
    if trunk_load > 0.0:
        model.appendBodyToJoint(1, pin.Inertia(trunk_load, np.zeros(3), _LOAD_INERTIA * trunk_load),
                                pin.SE3.Identity())
    feet = expand_contact_frames(model, tuple(spec.contact_frames), q0)
    soles = feet if spec.sole is not None else ()
    if spec.sole is not None:
        if not soles:  # (a preset without feet too)
            raise ConfigError("robot.sole", list(spec.sole), "is the size of the soles "
                              "centred on robot.contact_frames: give those frames")
        feet = add_sole_corners(model, soles, spec.sole)
    robot = Robot(model=model, ee_frame=TOOL_FRAME, task_axes=tuple(spec.task_axes),
                  base_joint=model.names[1], contact_frames=feet, sole_frames=soles,
                  name=spec.name, effort_limit_override=effort_limit)
    # the legs' inverse kinematics places a sole's centre, not its four corners
    legs = dataclasses.replace(robot, contact_frames=soles, sole_frames=()) if soles else robot
    for i, fid in enumerate(robot.contact_frame_ids):
        if model.frames[fid].parentJoint == 0:
            raise ConfigError(f"robot.contact_frames[{i}]", feet[i],
                              "is fixed to the world, not a foot of the robot")
    check_distinct_feet(robot, q0)
    if robot.contact_frames and not robot.floating_base:
        raise ConfigError("robot.contact_frames", list(feet),
                          "stand a legged robot's trunk on the ground: they need "
                          f"robot.root_joint = 'free_flyer' (it is {spec.root_joint!r}, "
                          "which holds the robot up by itself)")
    if robot.floating_base and not robot.contact_frames:
        raise ConfigError("robot.contact_frames", list(feet),
                          "a free_flyer root (robot.root_joint = 'free_flyer') needs the "
                          "frames that stand on the ground (the feet): without contacts "
                          "nothing holds the trunk up and the robot falls")
    if robot.floating_base:
        if spec.keyframe is None:  # no pose given: the legs by IK, the given joints kept
            q0 = start_pose(model, standing_pose(legs, q0), None,
                            tuple((n, v) for n, v in spec.start_joints
                                  if model.existJointName(n)), spec.root_joint,
                            ROOT_JOINT_NAME)
        q0 = settle(robot, q0, *pose_key(spec))
    if spec.stance_height is not None:
        if not robot.floating_base:
            raise ConfigError("robot.stance_height", spec.stance_height, "is a legged "
                              "robot's trunk height: it needs robot.root_joint = "
                              "'free_flyer' and robot.contact_frames")
        q0 = stance_at_height(legs, q0, spec.stance_height)
    return robot, q0


def pose_key(spec: UrdfRobotSpec) -> tuple[str, Any]:
    """The key (and its value) that chose the start pose, for messages about it."""
    if spec.start_joints:
        return "robot.start_joints", dict(spec.start_joints)
    if spec.start_trunk is not None:
        return "robot.start_trunk", list(spec.start_trunk)
    if spec.keyframe is None:
        return "robot.keyframe", ("(absent: a standing pose by inverse kinematics)"
                                  if spec.root_joint == "free_flyer"
                                  else "(absent: the neutral configuration)")
    return "robot.keyframe", spec.keyframe


def _mount_rail(model: pin.Model, spec: UrdfRobotSpec) -> None:
    """The carriage mass, the rail force limit and travel on the root prismatic joint."""
    jid = model.getJointId(ROOT_JOINT_NAME)
    model.appendBodyToJoint(jid, pin.Inertia(spec.rail_mass, np.zeros(3), np.eye(3) * 1e-2),
                            pin.SE3.Identity())
    iv, iq = model.idx_vs[jid], model.idx_qs[jid]
    effort = np.array(model.effortLimit)
    effort[iv] = spec.rail_effort_limit
    model.effortLimit = effort
    lower, upper = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    lower[iq], upper[iq] = -spec.rail_travel, spec.rail_travel
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper


def _attach_tool(model: pin.Model, spec: UrdfRobotSpec, object_mass: float) -> None:
    if not spec.tool_frame:
        raise ConfigError("robot.tool_frame", spec.tool_frame, "must name a frame")
    if model.existFrame(spec.tool_frame, pin.FrameType.BODY):
        parent = model.getFrameId(spec.tool_frame, pin.FrameType.BODY)
    elif model.existFrame(spec.tool_frame):
        parent = model.getFrameId(spec.tool_frame)
    else:
        names = sorted({f.name for f in model.frames})
        raise ConfigError("robot.tool_frame", spec.tool_frame, "is not a frame of the URDF"
                          + close_matches(spec.tool_frame, names))
    frame = model.frames[parent]
    if frame.parentJoint == 0:
        raise ConfigError("robot.tool_frame", spec.tool_frame, "is fixed to the world: no "
                          "joint of the robot moves it")
    placement = frame.placement * pin.SE3(np.eye(3), np.asarray(spec.tool_offset, float))
    if object_mass > 0.0:
        model.appendBodyToJoint(frame.parentJoint,
                                pin.Inertia(object_mass, placement.translation, np.zeros((3, 3))),
                                pin.SE3.Identity())
    model.addFrame(pin.Frame(TOOL_FRAME, frame.parentJoint, parent, placement,
                             pin.FrameType.OP_FRAME))


_LOAD_INERTIA = np.diag([0.2**2 + 0.1**2, 0.5**2 + 0.1**2, 0.5**2 + 0.2**2]) / 12.0
"""Inertia per kg of a trunk payload: a uniform 0.5 x 0.2 x 0.1 m box [m^2]."""


def root_body(model: pin.Model) -> str:
    """Name of the body frame carried by the root joint (the trunk of a legged robot)."""
    for frame in model.frames:
        if frame.parentJoint == 1 and frame.type == pin.FrameType.BODY:
            return frame.name
    raise ConfigError("robot.urdf", model.name, "has no body on its root joint")


GROUND_TOLERANCE = 0.005
"""After settling, every contact frame must lie within this of the ground [m]."""


def settle(robot: Robot, q: np.ndarray, key: str = "robot.keyframe",
           keyframe: Any = None) -> np.ndarray:
    """``q`` with the trunk height shifted so the lowest contact frame is at z = 0.

    Raises ConfigError (``key`` and its value ``keyframe``: what chose ``q``, by default
    the SRDF pose, None for the neutral configuration) when another contact frame then
    stays more than :data:`GROUND_TOLERANCE` above the ground: that pose does not stand.
    """
    q = np.asarray(q, float).copy()
    kin = robot.kinematics(q, robot.zero_v)
    heights = np.array([kin.position(f)[2] for f in robot.contact_frames])
    q[2] -= heights.min()
    lifted = heights - heights.min()
    if lifted.max() > GROUND_TOLERANCE:
        worst = robot.contact_frames[int(lifted.argmax())]
        pose = keyframe if keyframe is not None else "(absent: the neutral configuration)"
        # (settle is also called by plants with a pose of their own)
        raise ConfigError(key, pose, f"does not stand: contact frame "
                          f"{worst!r} is {1e3 * lifted.max():.1f} mm above the ground when "
                          "the lowest one touches it (choose a standing pose: a group_state "
                          "of the SRDF or robot.start_joints; or check robot.contact_frames)")
    return q

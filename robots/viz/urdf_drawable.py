"""A URDF robot as a Drawable: decimated visual meshes moved by Pinocchio's kinematics.

Shapes hang off one scene node per joint of the robot's model (``root_joint``,
``FL_hip_joint``, ..., ``joint6``); their placements are the joints' world poses from
``pin.forwardKinematics`` on the same :class:`~robots.robot.Robot` the scenario builds
(gripper locked, rail carriage, tool frame), so a logged ``q`` is drawn as simulated.

A robot on a ``prismatic_x`` root gets a grey carriage and a rail (``scenery =
"rail"``); a robot with ground contacts gets a ground plane and one marker per contact
frame (``scenery = "ground"``).
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pinocchio as pin

from robots.robot import Robot
from robots.urdf import UrdfRobotSpec, build_urdf_robot
from robots.viz.meshes import DEFAULT_FRACTION, VisualPart, visual_parts
from robots.viz.shapes import Shape, translation

_Y_TO_Z = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0],
                    [0.0, 0.0, 0.0, 1.0]])
"""Turns meshcat's cylinder axis (local y) onto the URDF cylinder axis (local z)."""
CARRIAGE = (0.22, 0.16, 0.04)
"""Rail carriage box under a ``prismatic_x`` robot's base, x, y, z [m]."""
LANE_SPACING = {"ground": 1.2, "rail": 0.7, "none": 0.7}
"""Default lane spacing by scenery [m] (a B1 is about 0.5 m wide)."""


def _shape(part: VisualPart) -> Shape:
    dark = 0.2126 * part.rgba[0] + 0.7152 * part.rgba[1] + 0.0722 * part.rgba[2] < 0.4
    tint = "dark" if dark else "primary"
    offset = part.placement @ _Y_TO_Z if part.kind == "cylinder" else part.placement
    return Shape(part.name, part.joint, part.kind, part.size, offset, tint, mesh=part.mesh)


class UrdfDrawable:
    """Drawable of a URDF :class:`Robot` (see the module docstring).

    Args:
        robot: the robot whose ``q`` is drawn (its model gives the kinematics).
        spec: the :class:`~robots.urdf.UrdfRobotSpec` it was built from (gives the meshes).
        fraction: share of mesh triangles kept [-].
    """

    def __init__(self, robot: Robot, spec, fraction: float = DEFAULT_FRACTION) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.task_axes = tuple(robot.task_axes)
        parts = [p for p in visual_parts(spec, fraction) if self.model.existJointName(p.joint)]
        shapes = [_shape(p) for p in parts]
        self.rail = spec.root_joint == "prismatic_x"
        if self.rail:
            root = self.model.names[1]
            shapes.append(Shape("carriage", root, "box", CARRIAGE,
                                translation([0.0, 0.0, -CARRIAGE[2] / 2.0]), "neutral"))
        self.shapes = tuple(shapes)
        self.joints = tuple(dict.fromkeys(s.link for s in self.shapes))
        self.joint_ids = [self.model.getJointId(name) for name in self.joints]
        self.contact_frames = tuple(robot.contact_frames)
        self.contact_ids = [robot.frame_id(f) for f in self.contact_frames]
        self.scenery = "ground" if self.contact_frames else ("rail" if self.rail else "none")
        self.rail_z = -CARRIAGE[2] - 0.005
        """Height of the rail's top under a rail robot [m]."""
        self.ground_z = 0.0
        """Height of the ground [m] (contact frames are settled onto z = 0)."""
        self.floor_z = self.rail_z - 0.01 if self.scenery == "rail" else self.ground_z
        """Height of meshcat's grid [m]."""
        self.lane_spacing = LANE_SPACING[self.scenery]
        """Default sideways distance between two controllers' robots [m]."""

    def placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World pose (4x4, m) of every joint that carries shapes, at configuration q."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return {name: self.data.oMi[jid].homogeneous.copy()
                for name, jid in zip(self.joints, self.joint_ids, strict=True)}

    def base_position(self, q: np.ndarray) -> np.ndarray:
        """World point [m] where an external push on the base joint is drawn."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMi[self.robot.base_joint_id].translation.copy()

    def contact_points(self, q: np.ndarray) -> np.ndarray:
        """World positions (nc, 3) [m] of the contact frames at q."""
        if not self.contact_ids:
            return np.zeros((0, 3))
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return np.array([self.data.oMf[fid].translation for fid in self.contact_ids])

    def view_points(self, q: np.ndarray) -> np.ndarray:
        """World points (n, 3) [m] the camera should frame at q (joints, contacts)."""
        poses = self.placements(q)
        pts = [p[:3, 3] for p in poses.values()]
        return np.vstack(pts + [self.contact_points(q).reshape(-1, 3)])


@functools.lru_cache(maxsize=8)
def _from_spec_json(text: str, fraction: float) -> UrdfDrawable:
    fields = json.loads(text)
    object_mass = float(fields.pop("object_mass", 0.0))
    spec = UrdfRobotSpec.from_fields(fields)
    robot, _ = build_urdf_robot(spec, object_mass)
    return UrdfDrawable(robot, spec, fraction)


def from_meta(meta: dict, fraction: float = DEFAULT_FRACTION) -> UrdfDrawable:
    """The drawable of a run's log metadata (``meta["urdf_spec"]``, written by the runner:
    the resolved :class:`~robots.urdf.UrdfRobotSpec` and the object mass); cached."""
    fields = dict(meta["urdf_spec"])
    return _from_spec_json(json.dumps(fields, sort_keys=True), fraction)


def is_urdf_meta(meta: dict) -> bool:
    """Whether a log's metadata describes a robot from URDF."""
    return isinstance(meta, dict) and isinstance(meta.get("urdf_spec"), dict)

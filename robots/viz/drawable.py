"""What a robot looks like: named primitive shapes attached to named frames.

A :class:`Drawable` is the whole description the viewer needs: shapes fixed in link
frames, a placement function ``q -> {link: 4x4 world pose}``, and which world axes the
task vectors (``r``, ``u`` of a :class:`~scenarios.log.RunLog`) live on. Nothing here
imports meshcat. URDF robots are :class:`robots.viz.urdf_drawable.UrdfDrawable`: their
shapes are decimated meshes, their placements come from Pinocchio's forward kinematics.

Optional Drawable attributes the scene reads (planar-arm defaults in brackets):
``scenery`` (``"rail"``; or ``"ground"``, ``"none"``), ``rail_z`` (-0.085 m), ``ground_z``,
``contact_frames`` / ``contact_points(q)`` (none) and ``view_points(q)`` (camera framing).
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np
import pinocchio as pin

from robots.planar_arm import PlanarArmParams, build_planar_arm_model
from robots.robot import Robot, frame_index
from robots.viz.shapes import Shape, translation
from robots.viz.urdf_drawable import from_meta, is_urdf_meta


class Drawable(Protocol):
    """The drawable description of one robot (see the module docstring)."""

    shapes: tuple[Shape, ...]
    task_axes: tuple[int, ...]
    """World axes (0 = x, 1 = y, 2 = z) of the task vectors r and u."""

    def placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World pose (4x4, m) of every link that carries shapes, at configuration q."""
        ...

    def base_position(self, q: np.ndarray) -> np.ndarray:
        """World point [m] where an external push on the base is drawn."""
        ...


def _along_x(length: float) -> np.ndarray:
    """Offset of a cylinder of ``length`` [m] from the link origin along local +x."""
    m = translation([length / 2.0, 0.0, 0.0])
    m[:3, :3] = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # local y -> x
    return m


class PinocchioFrames:
    """Placements of named frames of a Pinocchio model (shared by every Drawable)."""

    def __init__(self, model: pin.Model, links: tuple[str, ...]) -> None:
        self.model = model
        self.data = model.createData()
        self.frame_ids = {name: frame_index(model, name) for name in links}

    def __call__(self, q: np.ndarray) -> dict[str, np.ndarray]:
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return {name: self.data.oMf[fid].homogeneous.copy() for name, fid in
                self.frame_ids.items()}


class PlanarArmDrawable:
    """The paper's base + arm + object as a base block, a rod and a sphere.

    q = [x_b, theta] (m, rad); theta is measured from +x towards +z (rotation about -y),
    so the object sits at (x_b + l cos theta, 0, l sin theta). The block is drawn just
    below the pivot, the sphere's volume grows with the object mass (5 kg: 3.5 cm radius).
    """

    task_axes = (0, 2)

    def __init__(self, params: PlanarArmParams | None = None) -> None:
        self.params = params or PlanarArmParams()
        length = self.params.arm_length
        radius = 0.035 * (self.params.object_mass / 5.0) ** (1.0 / 3.0)
        self.shapes = (
            Shape("block", "base", "box", (0.16, 0.10, 0.07), translation([0.0, 0.0, -0.045])),
            Shape("pivot", "base", "sphere", (0.018,), tint="neutral"),
            Shape("rod", "arm_link", "cylinder", (length, 0.012), _along_x(length)),
            Shape("object", "arm_link", "sphere", (float(np.clip(radius, 0.015, 0.08)),),
                  translation([length, 0.0, 0.0]), tint="dark"),
        )
        self._frames = PinocchioFrames(build_planar_arm_model(self.params), ("base", "arm_link"))

    @classmethod
    def from_robot(cls, robot: Robot) -> PlanarArmDrawable:
        """Geometry of a :func:`robots.planar_arm.planar_arm` robot (arm length from ``ee``)."""
        frame = robot.model.frames[robot.ee_frame_id]
        return cls(PlanarArmParams(arm_length=float(np.linalg.norm(frame.placement.translation))))

    def placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        return self._frames(q)

    def base_position(self, q: np.ndarray) -> np.ndarray:
        return np.array([float(q[0]), 0.0, -0.045])


def params_from_plant(plant: dict) -> PlanarArmParams:
    """:class:`PlanarArmParams` from a scenario's ``plant`` table (extra keys ignored)."""
    names = {f.name for f in dataclasses.fields(PlanarArmParams)}
    return PlanarArmParams(**{k: float(v) for k, v in plant.items() if k in names})


def drawable_for(obj) -> Drawable:
    """A Drawable for PlanarArmParams, a planar-arm Robot, a scenario dict or a Drawable.

    A log's metadata dict with ``urdf_spec`` (what the runner writes for a robot from URDF)
    gives a (cached) UrdfDrawable; a URDF ``Robot`` alone does not say where its meshes are:
    pass its log's ``meta`` or a ``UrdfDrawable(robot, spec)``.
    """
    if isinstance(obj, PlanarArmParams):
        return PlanarArmDrawable(obj)
    if isinstance(obj, Robot):
        if obj.model.name != "planar_base_arm":
            raise ValueError(f"no drawable description for robot model {obj.model.name!r}: "
                             "pass its run log's meta or a robots.viz.UrdfDrawable(robot, spec)")
        return PlanarArmDrawable.from_robot(obj)
    if isinstance(obj, dict):
        if is_urdf_meta(obj):
            return from_meta(obj)
        robot = obj.get("robot")
        if isinstance(robot, dict) and robot.get("kind") == "urdf":
            raise ValueError("a scenario dict does not say how its URDF robot was resolved: "
                             "pass the run log's meta (RunLog.meta) instead")
        return PlanarArmDrawable(params_from_plant(obj.get("plant", {})))
    if hasattr(obj, "shapes") and hasattr(obj, "placements"):
        return obj
    raise TypeError(f"cannot draw a {type(obj).__name__}")

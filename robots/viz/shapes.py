"""Shapes: the primitives a Drawable is made of, each rigidly attached to a link frame.

Shared by the planar-arm drawable (:mod:`robots.viz.drawable`) and the URDF one
(:mod:`robots.viz.urdf_drawable`). Nothing here imports meshcat.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np

from robots.viz.meshes import MeshData

ShapeKind = Literal["box", "cylinder", "sphere", "mesh"]


@dataclass(frozen=True)
class Shape:
    """One primitive, rigidly attached to a link frame.

    Attributes:
        name: scene-tree name of the shape (unique within its link).
        link: frame the shape is attached to.
        kind: ``box`` (size = x, y, z lengths [m]), ``cylinder`` (size = length, radius [m],
            axis along the shape frame's y, as in three.js), ``sphere`` (size = (radius,) [m])
            or ``mesh`` (size = (), the triangles in ``mesh``).
        size: dimensions [m], see ``kind``.
        offset: pose of the shape's centre in the link frame (4x4, translation in m).
        tint: ``"primary"`` takes the controller's colour, ``"dark"`` a darker shade of it,
            ``"neutral"`` is grey whatever the controller.
        mesh: vertices [m, in the shape frame] and faces of a ``mesh`` shape.
    """

    name: str
    link: str
    kind: ShapeKind
    size: tuple[float, ...]
    offset: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    tint: Literal["primary", "dark", "neutral"] = "primary"
    mesh: MeshData | None = dataclasses.field(default=None, compare=False, repr=False)



def translation(p) -> np.ndarray:
    """4x4 homogeneous translation by p [m]."""
    m = np.eye(4)
    m[:3, 3] = p
    return m

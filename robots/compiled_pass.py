"""The controller model's per-tick Pinocchio quantities in one compiled call.

:class:`CompiledPass` rebuilds a ``pin.Model`` joint by joint in the extension
(``_l1wbc_tick.DynamicsPass``, sources in ``robots/native/``: Pinocchio's own algorithms,
compiled header-only) from the model's numbers: joint kinds, parents, placements, axes,
link inertias, armature and gravity. At one (q, v) it then runs, in one call each, what
:class:`~robots.kinematics.Kinematics` and :class:`~robots.robot.Robot` compute in several:
:meth:`CompiledPass.kinematics` (forward kinematics with a = 0, the joint Jacobians, and
for each requested frame its origin's position, velocity, LOCAL_WORLD_ALIGNED linear
Jacobian and classical bias acceleration Jdot v: :class:`FramePass`) and
:meth:`CompiledPass.dynamics` (CRBA, symmetric, and the nonlinear effects h(q, v) on a
second data). Results are views of one fresh buffer per call, equal to the Python
calls' bit for bit on the robots tested (``tests/test_compiled_pass.py``).

Models with joints outside :data:`JOINT_KINDS` (mimic, composite, helical, ...) are not
rebuilt: :func:`unsupported_joints` names them and the caller keeps the Python calls.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.extension import extension, has_dynamics_pass

JOINT_KINDS = (
    "JointModelFreeFlyer", "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelPX",
    "JointModelPY", "JointModelPZ", "JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
    "JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned", "JointModelSpherical",
    "JointModelTranslation", "JointModelPlanar")
"""The joints the compiled pass rebuilds, in the order of ``robots/native/dynamics_pass.hpp``'s
``JointKind`` (an unbounded joint about an unaligned axis is not among them: Pinocchio's
Python binding does not expose its axis)."""
_AXIS = {"JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"}


def unsupported_joints(model: pin.Model) -> list[str]:
    """The names of ``model``'s joints the compiled pass cannot rebuild (empty: it can)."""
    return [f"{name} ({joint.shortname()})"
            for name, joint in zip(model.names[1:], model.joints[1:], strict=True)
            if joint.shortname() not in JOINT_KINDS]


@dataclass(slots=True)
class FramePass:
    """The requested frames at one (q, v): read-only views of one buffer, world axes.

    Attributes:
        positions: each frame's origin (frames, 3) [m].
        velocities: each origin's velocity (frames, 3) [m/s].
        jacobians: the origins' linear Jacobians stacked (3 frames, nv) (frame i: rows
            3 i to 3 i + 3).
        biases: the origins' Jdot v (classical, no gravity) stacked (3 frames,) [m/s^2].
    """

    positions: np.ndarray
    velocities: np.ndarray
    jacobians: np.ndarray
    biases: np.ndarray


def _placement(se3: pin.SE3) -> list[float]:
    return [*se3.rotation.reshape(-1).tolist(), *se3.translation.tolist()]


def model_arrays(model: pin.Model) -> dict[str, list]:
    """``model``'s numbers as the extension rebuilds it from (``robots/native/
    dynamics_pass.hpp``'s ``ModelSpec``): per joint after the universe its kind (an index
    into :data:`JOINT_KINDS`), parent, placement (12: rotation row-major, translation),
    axis (3) and link inertia (10: mass [kg], lever (3) [m], I's upper triangle [kg m^2]);
    the armature (nv) and gravity (3) [m/s^2].

    Raises:
        ValueError: a joint the extension cannot rebuild (:func:`unsupported_joints`).
    """
    bad = unsupported_joints(model)
    if bad:
        raise ValueError(f"the compiled pass cannot rebuild the joints {', '.join(bad)}")
    kinds, parents, placements, axes, inertias = [], [], [], [], []
    for i in range(1, model.njoints):
        joint = model.joints[i]
        name = joint.shortname()
        kinds.append(JOINT_KINDS.index(name))
        parents.append(int(model.parents[i]))
        placements += _placement(model.jointPlacements[i])
        axes += (joint.extract().axis.tolist() if name in _AXIS else [0.0, 0.0, 0.0])
        body = model.inertias[i]
        inertia = body.inertia
        inertias += [body.mass, *body.lever.tolist(), inertia[0, 0], inertia[0, 1],
                     inertia[0, 2], inertia[1, 1], inertia[1, 2], inertia[2, 2]]
    return {"kinds": kinds, "parents": parents, "placements": placements, "axes": axes,
            "inertias": inertias, "armature": model.armature.tolist(),
            "gravity": model.gravity.linear.tolist()}


class CompiledPass:
    """The compiled pass of one model and a fixed list of frames (see the module docstring).

    Args:
        model: the Pinocchio model (its joints all in :data:`JOINT_KINDS`).
        frames: the frame indices whose origins the pass reports, in this order.

    Raises:
        RuntimeError: the extension or its Pinocchio pass is not available.
        ValueError: a joint the pass cannot rebuild.
    """

    def __init__(self, model: pin.Model, frames: Sequence[int]) -> None:
        if not has_dynamics_pass():
            raise RuntimeError("the compiled Pinocchio pass is not built")
        self.frames = tuple(int(f) for f in frames)
        frame_joints, frame_placements = [], []
        for f in self.frames:
            frame_joints.append(int(model.frames[f].parentJoint))
            frame_placements += _placement(model.frames[f].placement)
        self.nv = model.nv
        arrays = model_arrays(model)
        self._pass = extension().DynamicsPass(
            arrays["kinds"], arrays["parents"], arrays["placements"], arrays["axes"],
            arrays["inertias"], arrays["armature"], arrays["gravity"], frame_joints,
            frame_placements, model.nq, model.nv)
        self.index = {f: i for i, f in enumerate(self.frames)}
        """Each frame's position in :attr:`frames` (its rows in a :class:`FramePass`)."""
        nv, k = model.nv, 3 * len(self.frames)
        sizes = [k, k, k * nv, k]
        self._slices = [slice(end - size, end)
                        for size, end in zip(sizes, np.cumsum(sizes).tolist(), strict=True)]
        self._dynamics_split = nv * nv

    def kinematics(self, q: np.ndarray, v: np.ndarray) -> FramePass:
        """The frames' kinematics at configuration ``q`` (nq,) and velocity ``v`` (nv,)."""
        buffer = self._pass.kinematics(q, v)
        buffer.setflags(write=False)
        p, w, j, b = self._slices
        return FramePass(buffer[p].reshape(-1, 3), buffer[w].reshape(-1, 3),
                         buffer[j].reshape(-1, self.nv), buffer[b])

    def dynamics(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M(q) (nv, nv), symmetric; h(q, v) (nv,) [N, N m]): views of a fresh buffer,
        the caller's to keep."""
        buffer = self._pass.dynamics(q, v)
        split = self._dynamics_split
        return buffer[:split].reshape(self.nv, self.nv), buffer[split:]

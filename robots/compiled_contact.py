"""The Pinocchio contact plant's internal step in one compiled call.

:class:`CompiledContactStep` rebuilds the plant's model in the extension
(``_l1wbc_tick.ContactStep``, sources in ``robots/native/contact_step.*``: Pinocchio's
own algorithms, compiled header-only) with the model's numbers (:func:`robots.compiled_pass.
model_arrays`) and the plant's point contacts, and runs one step of
:class:`robots.contact_plant.ContactPlant` with its ADMM solver, call for call as the
plant's Python path does: CRBA, the contact points and constraints (on a shaped ground
in two calls, the ground's nearest points found in Python between them), the
constraint Cholesky factorization, the free velocity, Pinocchio's ADMM solver of the
conic problem warm-started with the last impulses, the constrained velocity and the
integration. Floating-point results agree with the Python path to rounding (the products
are Eigen's, not numpy's): ``tests/test_compiled_contact.py`` holds them to 1e-10 per
step and over whole runs.

The plant uses it where the extension carries it (:func:`available`) and the run allows
it (the ADMM solver, joints :mod:`robots.compiled_pass` rebuilds); the Python path stays
the reference and runs everything else.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.compiled_pass import model_arrays, unsupported_joints
from robots.extension import extension
from robots.terrain import Ground, frame_of_normal


def available() -> bool:
    """Whether the active extension carries the compiled contact step."""
    module = extension()
    return module is not None and hasattr(module, "ContactStep")


def usable(model: pin.Model) -> bool:
    """Whether the compiled step can run ``model``: it is built, the root joint is a free
    flyer (as the plant's push assumes), and it rebuilds every joint."""
    return (available() and model.njoints > 1
            and model.joints[1].shortname() == "JointModelFreeFlyer"
            and not unsupported_joints(model))


@dataclass(slots=True)
class StepResult:
    """One internal step (n contacts): views of one fresh buffer, world axes.

    Attributes:
        q, v: the state after the step (nq,), (nv,).
        impulse: the contact impulses (3 n,) [N s] on the robot.
        points: the contact points at the step's start (n, 3) [m].
        tangent: the contact points' tangential velocities after the step (n, 2) [m/s].
        converged: the ADMM solver met its tolerances.
        iterations: ADMM iterations.
    """

    q: np.ndarray
    v: np.ndarray
    impulse: np.ndarray
    points: np.ndarray
    tangent: np.ndarray
    converged: bool
    iterations: int


class CompiledContactStep:
    """The compiled step of one plant (see the module docstring).

    Args:
        model: the plant's model (its masses are the true ones).
        joints: each contact's parent joint.
        offsets: each contact's sphere centre in its joint's frame (n, 3) [m].
        mu: Coulomb friction coefficient.
        foot_radius: contact sphere radius [m].
        timestep: internal step h [s].
        baumgarte: fraction of a penetration corrected per step.
        tolerance: ADMM feasibility and complementarity tolerances [m/s, N s].

    Raises:
        RuntimeError: the extension or its contact step is not available.
        ValueError: a joint the extension cannot rebuild.
    """

    def __init__(self, model: pin.Model, joints: Sequence[int], offsets: Sequence[np.ndarray],
                 mu: float, foot_radius: float, timestep: float, baumgarte: float,
                 tolerance: float) -> None:
        if not available():
            raise RuntimeError("the compiled contact step is not built")
        arrays = model_arrays(model)
        flat = [float(x) for offset in offsets for x in np.asarray(offset, float).reshape(3)]
        self._step = extension().ContactStep(
            arrays["kinds"], arrays["parents"], arrays["placements"], arrays["axes"],
            arrays["inertias"], arrays["armature"], arrays["gravity"], model.nq, model.nv,
            [int(j) for j in joints], flat, float(mu), float(foot_radius), float(timestep),
            float(baumgarte), float(tolerance))
        nq, nv, n = model.nq, model.nv, len(joints)
        ends = np.cumsum([nq, nv, 3 * n, 3 * n, 2 * n]).tolist()
        self._slices = [slice(a, b) for a, b in zip([0, *ends[:-1]], ends, strict=True)]

    def substep(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                push: np.ndarray | None, impulse_guess: np.ndarray) -> StepResult:
        """One step on the plane z = 0 from (q, v) under the efforts tau (nv,) [N m] (zero
        where unactuated) and the world push (3,) [N] on the root joint (None: none), the
        solver warm-started with ``impulse_guess`` (3 n,) [N s]."""
        return self._result(*self._step.substep(q, v, tau, push, impulse_guess))

    def substep_on_ground(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                          push: np.ndarray | None, impulse_guess: np.ndarray,
                          ground: Ground) -> tuple[StepResult, np.ndarray]:
        """As :meth:`substep` on a shaped ground: the foot spheres' centres at q, each
        one's nearest point on ``ground`` (:meth:`~robots.terrain.Ground.closest_point`,
        in Python, the terrain's one implementation) and its contact frame place the
        constraints; the impulses come in each frame's axes (t1, t2, n). Returns the
        step and the frames (n, 3, 3)."""
        nearest, normals, distance = ground.closest_point(self._step.centres(q))
        frames = frame_of_normal(normals)
        result = self._result(*self._step.substep_on_ground(
            q, v, tau, push, impulse_guess, frames.reshape(-1), nearest.reshape(-1),
            distance))
        return result, frames

    def _result(self, buffer: np.ndarray, converged: bool, iterations: int) -> StepResult:
        q_next, v_next, impulse, points, tangent = (buffer[s] for s in self._slices)
        return StepResult(q_next, v_next, impulse, points.reshape(-1, 3),
                          tangent.reshape(-1, 2), converged, iterations)

"""A Pinocchio model plus the task-space conventions the controllers rely on.

The task is the world-frame position of one frame (the end effector) along chosen
world axes. The task state is interleaved per axis, as in the paper:
``X = [p_1, pdot_1, p_2, pdot_2, ...]`` (m, m/s), world frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class TaskKinematics:
    """End-effector kinematics at one (q, v).

    Attributes:
        position: EE position along the task axes, world frame [m], shape (k,).
        velocity: EE velocity along the task axes, world frame [m/s], shape (k,).
        jacobian: d position / d v, shape (k, nv) [m per unit of v].
        bias_acceleration: Jdot v, the EE acceleration at zero joint acceleration
            (without gravity), shape (k,) [m/s^2].
    """

    position: np.ndarray
    velocity: np.ndarray
    jacobian: np.ndarray
    bias_acceleration: np.ndarray

    @property
    def state(self) -> np.ndarray:
        """Interleaved task state X = [p_1, v_1, p_2, v_2, ...]."""
        return interleave(self.position, self.velocity)


def interleave(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """[p_1, v_1, p_2, v_2, ...] from positions and velocities."""
    x = np.empty(2 * len(position))
    x[0::2] = position
    x[1::2] = velocity
    return x


@dataclass
class Robot:
    """A Pinocchio model, its end-effector frame, and the tracked world axes.

    Each instance owns its ``pin.Data``; a plant and a controller built from the same
    description must each have their own ``Robot`` (they may also differ in masses).

    Attributes:
        model: the Pinocchio model (all joints actuated unless ``actuation`` says otherwise).
        ee_frame: name of the end-effector frame.
        task_axes: world axes tracked (0 = x, 1 = y, 2 = z).
        base_joint: name of the joint that external pushes act on.
    """

    model: pin.Model
    ee_frame: str
    task_axes: tuple[int, ...]
    base_joint: str
    data: pin.Data = field(init=False, repr=False)
    ee_frame_id: int = field(init=False)
    base_joint_id: int = field(init=False)

    def __post_init__(self) -> None:
        if not self.model.existFrame(self.ee_frame):
            raise ValueError(f"frame {self.ee_frame!r} is not in model {self.model.name!r}")
        self.data = self.model.createData()
        self.ee_frame_id = self.model.getFrameId(self.ee_frame)
        self.base_joint_id = self.model.getJointId(self.base_joint)
        self._axes = list(self.task_axes)

    @property
    def task_dim(self) -> int:
        """Number of tracked task axes k."""
        return len(self.task_axes)

    @property
    def effort_limit(self) -> np.ndarray:
        """Per-joint effort limits from the model [N or N m]; inf where unlimited."""
        return np.asarray(self.model.effortLimit, dtype=float)

    def kinematics(self, q: np.ndarray, v: np.ndarray) -> TaskKinematics:
        """End-effector position, velocity, Jacobian and Jdot v, all from Pinocchio."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacement(model, data, self.ee_frame_id)
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        jac = pin.computeFrameJacobian(model, data, q, self.ee_frame_id, frame)[self._axes]
        vel = pin.getFrameVelocity(model, data, self.ee_frame_id, frame).linear[self._axes]
        acc = pin.getFrameClassicalAcceleration(model, data, self.ee_frame_id, frame)
        return TaskKinematics(
            position=data.oMf[self.ee_frame_id].translation[self._axes].copy(),
            velocity=vel.copy(),
            jacobian=jac.copy(),
            bias_acceleration=acc.linear[self._axes].copy(),
        )

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) (symmetric, nv x nv)."""
        m = pin.crba(self.model, self.data, q)
        return np.triu(m) + np.triu(m, 1).T

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(q, v) = C(q, v) v + g(q) so that M a + h = tau."""
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Generalized gravity g(q)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

"""One kinematics pass per control tick, shared by the controller, the allocator and the logs.

:class:`Kinematics` is built once per tick from a robot and its measured (q, v). Its
constructor runs ONE forward-kinematics pass (placements, spatial velocities and the
zero-acceleration spatial accelerations) and the joint Jacobians; every frame quantity
after that is a lookup by frame name, cached for the tick:

* :meth:`Kinematics.position` -- frame origin, world frame [m];
* :meth:`Kinematics.rotation` -- frame orientation, world frame;
* :meth:`Kinematics.jacobian` -- d(origin velocity)/dv, LOCAL_WORLD_ALIGNED (3, nv);
* :meth:`Kinematics.velocity` -- origin velocity, world axes [m/s];
* :meth:`Kinematics.bias_acceleration` -- Jdot v of the origin, world axes [m/s^2]
  (classical acceleration at zero joint acceleration, no gravity);
* :meth:`Kinematics.task` -- the robot's task point along its task axes
  (:class:`TaskKinematics`: what the Cartesian controllers track).

Joint-space dynamics of the same (q, v), M(q) and h(q, v), are computed on demand on a
second ``pin.Data`` (Pinocchio's dynamics algorithms overwrite the kinematic buffers).
Where the robot has a compiled pass (:mod:`robots.compiled_pass`), the pass and the
dynamics are one compiled call each, with the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from robots.linalg import lapack


@runtime_checkable
class KinematicModel(Protocol):
    """What :class:`Kinematics` reads of a robot (:class:`robots.robot.Robot` is one).

    Attributes:
        model, data: the Pinocchio model and the ``pin.Data`` each pass writes.
        zero_v: zeros (nv,): the joint acceleration of the pass (bias accelerations).
        kinematics_pass: counter of passes on ``data`` (a pass increments it; an object of
            an older pass refuses lookups).
        ee_frame_id: the task point's frame index; axes_rows: the rows of its task axes
            in a world 3-vector (a slice or a list of indices).
    """

    model: pin.Model
    data: pin.Data
    zero_v: np.ndarray
    kinematics_pass: int
    ee_frame_id: int
    axes_rows: slice | list[int]

    def frame_id(self, frame: str | int) -> int:
        """Index of a frame given by name or index."""
        ...

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (nv, nv), symmetric."""
        ...

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(q, v) (nv,)."""
        ...


_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_WORLD = pin.ReferenceFrame.WORLD


@dataclass(slots=True)
class TaskKinematics:
    """The task point's kinematics along the task axes at one (q, v).

    A value built every control tick: treat it as read-only (it is not frozen because a
    frozen dataclass costs a microsecond per construction, a few percent of a tick).

    Attributes:
        position: task-point position along the task axes, world frame [m], shape (k,).
        velocity: its velocity along the task axes, world frame [m/s], shape (k,).
        jacobian: d position / d v, shape (k, nv) [m per unit of v].
        bias_acceleration: Jdot v, the acceleration at zero joint acceleration (without
            gravity), shape (k,) [m/s^2].
    """

    position: np.ndarray
    velocity: np.ndarray
    jacobian: np.ndarray
    bias_acceleration: np.ndarray
    state: np.ndarray = field(init=False)
    """Interleaved task state X = [p_1, v_1, p_2, v_2, ...] [m, m/s]."""
    _force_map: np.ndarray | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        self.state = interleave(self.position, self.velocity)

    def force_map(self) -> np.ndarray:
        """P = (J J^T)^-1 J, shape (k, nv): the task force [N] that generalized efforts
        tau_g realize is F = P tau_g, the least-squares solution of J^T F = tau_g (exact
        when tau_g is in the range of J^T). Computed once per tick; read-only.

        J J^T is symmetric positive definite when J has full row rank, so this is one
        Cholesky solve (LAPACK ``dposv``); at a singularity of the task it is not, and
        ``numpy.linalg.LinAlgError`` is raised.
        """
        if self._force_map is None:
            jac = self.jacobian
            _, solution, info = lapack().dposv(jac.dot(jac.T), jac)
            if info != 0:
                raise np.linalg.LinAlgError(
                    f"J J^T of the task is not positive definite (LAPACK dposv info {info}): "
                    "the task Jacobian has lost rank")
            solution.setflags(write=False)
            self._force_map = solution
        return self._force_map


def interleave(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """[p_1, v_1, p_2, v_2, ...] from positions and velocities."""
    x = np.empty(2 * len(position))
    x[0::2] = position
    x[1::2] = velocity
    return x


class Kinematics:
    """A robot's kinematics at one measured (q, v): one pass, then lookups by frame name.

    Where the robot has a compiled pass (:meth:`robots.robot.Robot.compiled_pass`: the
    extension is built and the model's joints can be rebuilt), the pass is that one call:
    the task frame's and the contact frames' positions, velocities, Jacobians and Jdot v,
    and on demand M and h, all bit for bit Pinocchio's Python results. Any other lookup
    (another frame, a rotation, a spatial quantity) runs Pinocchio's Python pass on
    ``robot.data`` the first time it is needed in the tick.

    Args:
        robot: the model whose ``data`` this pass writes (each tick's object is valid
            until the next :class:`Kinematics` of the same robot is built).
        q: generalized position (nq,) in Pinocchio's ordering [m, rad, quaternion].
        v: generalized velocity (nv,) [m/s, rad/s] (free-flyer twist in the base frame).
        t: time of the measurement [s] (for references that depend on time).
    """

    __slots__ = ("robot", "q", "v", "t", "_pass", "_frames", "_jacobians", "_biases", "_task",
                 "_mass", "_nle", "_compiled", "_computed", "_python_done")

    def __init__(self, robot: KinematicModel, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> None:
        # t as a Python float (the same number): the legged layer's per-foot arithmetic
        # on a numpy scalar costs several times more
        self.robot, self.q, self.v, self.t = robot, q, v, float(t)
        robot.kinematics_pass += 1
        self._pass = robot.kinematics_pass
        compiled = getattr(robot, "compiled_pass", None)
        self._compiled = compiled() if compiled is not None else None
        if self._compiled is not None:
            self._computed = self._compiled.kinematics(q, v)
            self._python_done = False
        else:
            self._computed = None
            self._python_pass()
        self._frames: dict[int, pin.SE3] = {}
        self._jacobians: dict[int, np.ndarray] = {}
        self._biases: dict[int, np.ndarray] = {}
        self._task: TaskKinematics | None = None
        self._mass: np.ndarray | None = None
        self._nle: np.ndarray | None = None

    def _python_pass(self) -> None:
        """Pinocchio's Python pass on ``robot.data``: placements, velocities, zero-
        acceleration accelerations and the joint Jacobians."""
        robot = self.robot
        pin.forwardKinematics(robot.model, robot.data, self.q, self.v, robot.zero_v)
        pin.computeJointJacobians(robot.model, robot.data)
        self._python_done = True

    def _check(self) -> None:
        if self._pass != self.robot.kinematics_pass:
            raise RuntimeError("this Kinematics is stale: a newer pass of the same robot has "
                               "overwritten its buffers (build one per tick and use it)")

    def _row(self, frame_id: int) -> int:
        """The frame's index in the compiled pass, or -1 (then the Python pass is run)."""
        self._check()
        if self._compiled is not None:
            row = self._compiled.index.get(frame_id, -1)
            if row >= 0:
                return row
            if not self._python_done:
                self._python_pass()
        return -1

    # --- frames --------------------------------------------------------------------

    def _placement(self, frame_id: int) -> pin.SE3:
        self._check()
        if not self._python_done:
            self._python_pass()
        placement = self._frames.get(frame_id)
        if placement is None:
            placement = pin.updateFramePlacement(self.robot.model, self.robot.data, frame_id)
            self._frames[frame_id] = placement
        return placement

    def position(self, frame: str | int) -> np.ndarray:
        """Origin of ``frame`` in the world frame [m], shape (3,)."""
        fid = self.robot.frame_id(frame)
        row = self._row(fid)
        if row >= 0:
            return self._computed.positions[row].copy()
        return self._placement(fid).translation.copy()

    def rotation(self, frame: str | int) -> np.ndarray:
        """Orientation of ``frame`` (world_R_frame), shape (3, 3)."""
        return self._placement(self.robot.frame_id(frame)).rotation.copy()

    def jacobian(self, frame: str | int) -> np.ndarray:
        """Linear Jacobian of the origin of ``frame``, world axes, shape (3, nv).

        Cached for the tick and read-only (copy it to modify it)."""
        fid = self.robot.frame_id(frame)
        row = self._row(fid)
        if row >= 0:
            return self._computed.jacobians[3 * row:3 * row + 3]
        cached = self._jacobians.get(fid)
        if cached is None:
            self._placement(fid)
            cached = pin.getFrameJacobian(self.robot.model, self.robot.data, fid, _LWA)[:3]
            cached.setflags(write=False)
            self._jacobians[fid] = cached
        return cached

    def spatial_jacobian(self, frame: str | int) -> np.ndarray:
        """6 x nv Jacobian [linear; angular] of ``frame``, LOCAL_WORLD_ALIGNED."""
        fid = self.robot.frame_id(frame)
        self._placement(fid)
        return pin.getFrameJacobian(self.robot.model, self.robot.data, fid, _LWA)

    def velocity(self, frame: str | int) -> np.ndarray:
        """Velocity of the origin of ``frame``, world axes [m/s], shape (3,)."""
        fid = self.robot.frame_id(frame)
        row = self._row(fid)
        if row >= 0:
            return self._computed.velocities[row].copy()
        self._placement(fid)
        return pin.getFrameVelocity(self.robot.model, self.robot.data, fid, _LWA).linear.copy()

    def angular_velocity(self, frame: str | int) -> np.ndarray:
        """Angular velocity of ``frame``, world axes [rad/s], shape (3,)."""
        fid = self.robot.frame_id(frame)
        self._placement(fid)
        return pin.getFrameVelocity(self.robot.model, self.robot.data, fid, _LWA).angular.copy()

    def bias_acceleration(self, frame: str | int) -> np.ndarray:
        """Jdot v of the origin of ``frame`` (classical, no gravity), world axes [m/s^2].

        Cached for the tick and read-only."""
        fid = self.robot.frame_id(frame)
        row = self._row(fid)
        if row >= 0:
            return self._computed.biases[3 * row:3 * row + 3]
        cached = self._biases.get(fid)
        if cached is None:
            self._placement(fid)
            acc = pin.getFrameClassicalAcceleration(self.robot.model, self.robot.data, fid,
                                                    _LWA)
            cached = acc.linear.copy()
            cached.setflags(write=False)
            self._biases[fid] = cached
        return cached

    def spatial_bias_acceleration(self, frame: str | int) -> np.ndarray:
        """[linear (classical); angular] Jdot v of ``frame``, world axes, shape (6,)."""
        fid = self.robot.frame_id(frame)
        self._placement(fid)
        acc = pin.getFrameClassicalAcceleration(self.robot.model, self.robot.data, fid, _LWA)
        return np.concatenate([acc.linear, acc.angular])

    def _first_row(self, frames: tuple[int, ...]) -> int:
        """The compiled pass's row of ``frames[0]`` when the frames are consecutive rows of
        it (a robot's contact frames are), else -1."""
        if self._computed is None or not frames:
            return -1
        self._check()
        first = self._compiled.index.get(frames[0], -1)
        if first >= 0 and self._compiled.frames[first:first + len(frames)] == frames:
            return first
        return -1

    def points(self, frames: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """The origins' positions [m] and velocities [m/s] (len(frames), 3), world axes, of
        the frames (indices): read-only views of the compiled pass where the frames are
        consecutive in it (a robot's contact frames are), else stacked from the lookups."""
        computed, first = self._computed, self._first_row(frames)
        if first >= 0:
            rows = slice(first, first + len(frames))
            positions, velocities = computed.positions[rows], computed.velocities[rows]
            positions.flags.writeable = velocities.flags.writeable = False
            return positions, velocities
        if not frames:
            return np.zeros((0, 3)), np.zeros((0, 3))
        return (np.array([self.position(f) for f in frames]),
                np.array([self.velocity(f) for f in frames]))

    def stacked(self, frames: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """The linear Jacobians (3 n, nv) and Jdot v (3 n,) of the frames (indices) stacked:
        views of the compiled pass where the frames are consecutive in it (a robot's
        contact frames are), else stacked from the lookups."""
        computed, first = self._computed, self._first_row(frames)
        if first >= 0:
            rows = slice(3 * first, 3 * (first + len(frames)))
            return computed.jacobians[rows], computed.biases[rows]
        if not frames:
            return np.zeros((0, self.robot.model.nv)), np.zeros(0)
        return (np.vstack([self.jacobian(f) for f in frames]),
                np.concatenate([self.bias_acceleration(f) for f in frames]))

    # --- the task point ------------------------------------------------------------

    @property
    def task(self) -> TaskKinematics:
        """The robot's task point (``robot.ee_frame``) along ``robot.task_axes``."""
        if self._task is None:
            robot = self.robot
            fid, axes = robot.ee_frame_id, robot.axes_rows
            row = self._row(fid)
            if row >= 0:
                c = self._computed
                jac = c.jacobians[3 * row:3 * row + 3][axes]
                self._task = TaskKinematics(
                    position=c.positions[row][axes].copy(),
                    velocity=c.velocities[row][axes].copy(), jacobian=jac,
                    bias_acceleration=c.biases[3 * row:3 * row + 3][axes].copy())
                return self._task
            model, data = robot.model, robot.data
            placement = self._placement(fid)
            jac = pin.getFrameJacobian(model, data, fid, _LWA)[axes]
            vel = pin.getFrameVelocity(model, data, fid, _LWA).linear[axes]
            acc = pin.getFrameClassicalAcceleration(model, data, fid, _LWA).linear[axes]
            # the Jacobian is a fresh array (a row view of it is safe); a Motion's .linear
            # lives in the Motion object, so velocity and acceleration are copied
            self._task = TaskKinematics(position=placement.translation[axes].copy(),
                                        velocity=vel.copy(), jacobian=jac,
                                        bias_acceleration=acc.copy())
        return self._task

    # --- dynamics (second pin.Data) ------------------------------------------------

    def mass_matrix(self) -> np.ndarray:
        """M(q) of this robot model, symmetric (nv, nv)."""
        if self._mass is None:
            if self._compiled is not None:
                self._mass, self._nle = self._compiled.dynamics(self.q, self.v)
            else:
                self._mass = self.robot.mass_matrix(self.q)
        return self._mass

    def nonlinear_effects(self) -> np.ndarray:
        """h(q, v) = C(q, v) v + g(q), so that M a + h = S^T tau + J_c^T f."""
        if self._nle is None:
            if self._compiled is not None:
                self._mass, self._nle = self._compiled.dynamics(self.q, self.v)
            else:
                self._nle = self.robot.nonlinear_effects(self.q, self.v)
        return self._nle

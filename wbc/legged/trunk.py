"""The trunk of a legged robot: its reference (start pose, the gait's path, a sway) and the
trunk PD that tracks it, as accelerations of the free-flyer rows.

Conventions: the free flyer's velocity v[:6] is Pinocchio's (linear, angular) in the base
frame; world frame z up. The reference is the start pose, carried along the gait's planar
path (:mod:`wbc.legged.velocity`: moved and turned about the vertical) and swayed about it
by :class:`TrunkSway`. :class:`TrunkTracker` computes the trunk
rows of the whole-body QP's posture reference: a PD on position and orientation towards
the reference, with its feed-forward, in the base frame (spatial accelerations, i.e. the
classical acceleration minus omega x v).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.extension import extension
from wbc.legged.trunk_loop import TrunkL1
from wbc.legged.velocity import PlacedPath
from wbc.task_space import Reference


@dataclass(frozen=True)
class TrunkSway:
    """Trunk reference about its start pose: z0 + h sin(w t), roll/pitch = A sin(w t).

    Attributes:
        height_amplitude: h [m]. roll_amplitude_deg, pitch_amplitude_deg: [deg].
        frequency: w / 2 pi [Hz].
    """

    height_amplitude: float = 0.0
    roll_amplitude_deg: float = 0.0
    pitch_amplitude_deg: float = 0.0
    frequency: float = 0.0

    @property
    def still(self) -> bool:
        """True when the reference is the start pose at every instant."""
        return self.frequency == 0.0 or not (self.height_amplitude or self.roll_amplitude_deg
                                             or self.pitch_amplitude_deg)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(dz, ddz, dddz) [m, m/s, m/s^2] and (roll, pitch, their rates, accels) [rad]."""
        if self.still:
            return _STILL
        w = 2.0 * math.pi * self.frequency
        s, c = math.sin(w * t), math.cos(w * t)
        height = self.height_amplitude * np.array([s, w * c, -w * w * s])
        angles = np.radians([self.roll_amplitude_deg, self.pitch_amplitude_deg])
        return height, angles * s, angles * (w * c), angles * (-w * w * s)


_STILL = (np.zeros(3), np.zeros(2), np.zeros(2), np.zeros(2))
for _array in _STILL:
    _array.setflags(write=False)
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)



def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class TrunkTracker:
    """The trunk reference of a run and the trunk PD (or L1 loop) that tracks it.

    The reference is the start pose carried along the gait's planar path (its position in
    the horizontal plane, turned about the vertical by the path's heading), swayed about
    it: position (x_path, y_path, z_start + dz), orientation Rz(psi) R_start R_sway, with
    their velocities and accelerations.

    Args:
        start: the trunk's world pose at the run's first tick.
        sway: the sway about the reference.
        kp, kd: trunk PD gains [1/s^2, 1/s] (position and orientation alike).
        path: the gait's planar path, placed in the world where the trunk starts (None:
            the start pose holds).
        loop: the trunk's L1 loop on (z, roll, pitch), or None for the PD alone.
    """

    def __init__(self, start: pin.SE3, sway: TrunkSway, kp: float, kd: float,
                 path: PlacedPath | None = None, loop: TrunkL1 | None = None,
                 compiled: bool = True) -> None:
        self.start, self.sway, self.kp, self.kd = start, sway, float(kp), float(kd)
        self.start_rpy = pin.rpy.matrixToRpy(start.rotation)
        self._start_rotation = np.ascontiguousarray(start.rotation)
        self._start_translation = np.ascontiguousarray(start.translation)
        self.path = path
        self._held = (float(start.translation[0]), float(start.translation[1]),
                      0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.loop = loop
        module = extension() if compiled else None
        self._compiled_pd = getattr(module, "trunk_pd", None) if sway.still else None
        """The extension's trunk PD of a reference without sway (``wbc/legged/native/``: the
        same formulas in one call), or None: numpy."""
        self._compiled_state = getattr(module, "trunk_state", None)
        """The extension's :func:`trunk_state` from q and v, or None."""
        self._loop_reference = Reference(np.array(
            [self._start_translation[2], self.start_rpy[0], self.start_rpy[1]]), _ZERO3)
        """A still reference's target of the loop (height, roll, pitch), the same each tick
        (read, never written, by the loop)."""

    def planar(self, t: float) -> tuple[float, ...]:
        """The path at time t, as the trunk PD reads it: (x, y [m], vx, vy [m/s], ax, ay
        [m/s^2], world; psi [rad], its rate [rad/s] and acceleration [rad/s^2], the path's
        turn since the start)."""
        return self._held if self.path is None else self.path.planar(t)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The reference at time t for a force planner: (roll, pitch, yaw) [rad], their
        rates [rad/s] (the sway's, and the path's yaw rate), position [m] and velocity
        [m/s], world frame."""
        height, angles, rates, _ = self.sway.at(t)
        x, y, vx, vy, _, _, psi, psi_rate, _ = self.planar(t)
        rpy = self.start_rpy + np.array([angles[0], angles[1], psi])
        position = np.array([x, y, self.start.translation[2] + height[0]])
        return (rpy, np.array([rates[0], rates[1], psi_rate]), position,
                np.array([vx, vy, height[1]]))

    def references(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                      np.ndarray]:
        """:meth:`reference` at each of ``times`` (n,) [s], stacked (n, 3) each: what a force
        planner reads over its horizon. A reference without sway in a few array operations
        (the same numbers), a swaying one's time by time."""
        if not self.sway.still:
            return tuple(np.array(part) for part in zip(*map(self.reference, times), strict=True))
        n = len(times)
        # (in Python floats: numpy scalars would make each float operation ~10x dearer)
        planar = np.array([self.planar(t) for t in np.asarray(times, float).tolist()]
                          ).reshape(n, 9)
        position = np.empty((n, 3))
        position[:, :2] = planar[:, :2]
        position[:, 2] = self.start.translation[2]  # (+ the still sway's zero height)
        velocity = np.zeros((n, 3))
        velocity[:, :2] = planar[:, 2:4]
        rpy = np.empty((n, 3))
        rpy[:] = self.start_rpy
        rpy[:, 2] += planar[:, 6]
        rates = np.zeros((n, 3))
        rates[:, 2] = planar[:, 7]
        return rpy, rates, position, velocity

    def acceleration(self, pose: pin.SE3, v: np.ndarray, t: float,
                     q: np.ndarray | None = None) -> np.ndarray:
        """The trunk rows (6,) of the posture reference at the measured ``pose`` and free-flyer
        velocity ``v[:6]``: spatial accelerations in the base frame [m/s^2, rad/s^2]. With a
        loop, height, roll and pitch come from it (its wrench is updated).

        Runs every tick. Given ``q`` (whose first 7 entries are ``pose``), a reference
        without sway is the extension's one call where it is built (the same formulas, to
        rounding: a test). In numpy, the pose's rotation and translation are read once
        (each read copies), and the 3 x 3 products are ``ndarray.dot`` (half the cost of
        ``@`` at this size, the same numbers)."""
        planar = self.planar(t)
        if self._compiled_pd is not None and q is not None:
            loop = None
            q, v = np.ascontiguousarray(q), np.ascontiguousarray(v)
            if self.loop is not None:
                state = (self._compiled_state(q, v) if self._compiled_state is not None
                         else trunk_state(pose, v))
                loop = self.loop.acceleration(state, self._loop_reference)
            return self._compiled_pd(q, v, planar, self._start_translation,
                                     self._start_rotation, self.kp, self.kd, loop)
        rot, translation = pose.rotation, pose.translation
        rot_t = rot.T
        v_lin, omega = v[:3], v[3:6]
        x, y, vx, vy, ax, ay, psi, psi_rate, psi_acc = planar
        turned = self._start_rotation if psi == 0.0 else _rz(psi).dot(self._start_rotation)
        w, u = omega, v_lin  # classical -> spatial: subtract omega x v (no np.cross: slow)
        coriolis = np.array([w[1] * u[2] - w[2] * u[1], w[2] * u[0] - w[0] * u[2],
                             w[0] * u[1] - w[1] * u[0]])
        z_start = self._start_translation[2]
        if self.sway.still:
            height = None
            acc_world = (self.kp * (np.array([x, y, z_start]) - translation)
                         + self.kd * (np.array([vx, vy, 0.0]) - rot.dot(v_lin))
                         + np.array([ax, ay, 0.0]))
            feed = None
            angular = (self.kp * pin.log3(rot_t.dot(turned))
                       + self.kd * (rot_t.dot(np.array([0.0, 0.0, psi_rate])) - omega)
                       + rot_t.dot(np.array([0.0, 0.0, psi_acc])))
        else:
            height, angles, rates, accels = self.sway.at(t)
            p_ref = np.array([x, y, z_start + height[0]])
            v_ref = np.array([vx, vy, height[1]])
            rot_ref = turned.dot(pin.rpy.rpyToMatrix(angles[0], angles[1], 0.0))
            acc_world = (self.kp * (p_ref - translation) + self.kd * (v_ref - rot.dot(v_lin))
                         + np.array([ax, ay, height[2]]))
            sway_rate = turned.dot(np.array([rates[0], rates[1], 0.0]))
            omega_ref = sway_rate + np.array([0.0, 0.0, psi_rate])
            # d/dt (Rz(psi) R_start rates) = Rz R_start accels + psi rate z x (its rate)
            alpha_ref = (turned.dot(np.array([accels[0], accels[1], 0.0]))
                         + np.array([-psi_rate * sway_rate[1], psi_rate * sway_rate[0],
                                     psi_acc]))
            feed = rot_t.dot(alpha_ref)
            angular = (self.kp * pin.log3(rot_t.dot(rot_ref))
                       + self.kd * (rot_t.dot(omega_ref) - omega) + feed)
        if self.loop is not None:  # height, roll and pitch from the L1 loop
            rpy = self.start_rpy
            if height is None:
                reference = self._loop_reference
            else:
                reference = Reference(
                    np.array([z_start + height[0], rpy[0] + angles[0], rpy[1] + angles[1]]),
                    np.array([height[1], rates[0], rates[1]]))
            loop = self.loop.acceleration(trunk_state(pose, v, rot, translation), reference)
            acc_world[2] = loop[0] if height is None else loop[0] + height[2]
            angular[:2] = loop[1:] if feed is None else loop[1:] + feed[:2]
        a = np.empty(6)
        a[:3] = rot_t.dot(acc_world) - coriolis
        a[3:6] = angular
        return a


def trunk_state(pose: pin.SE3, v: np.ndarray, rotation: np.ndarray | None = None,
                translation: np.ndarray | None = None) -> np.ndarray:
    """[z, zdot, roll, roll rate, pitch, pitch rate] of a free-flyer trunk: world height and
    vertical speed [m, m/s], roll and pitch [rad] and the angular velocity about the x and y
    axes of the heading frame (world axes turned by the trunk's yaw) [rad/s]: the roll and
    pitch rates for small tilts, at any heading. ``rotation`` and ``translation``:
    the pose's, where the caller holds them already."""
    rot = pose.rotation if rotation is None else rotation
    z = (pose.translation if translation is None else translation)[2]
    velocity, omega = rot.dot(v[:3]), rot.dot(v[3:6])
    rpy = pin.rpy.matrixToRpy(rot)
    c, s = math.cos(rpy[2]), math.sin(rpy[2])  # the rates in the heading frame
    return np.array([z, velocity[2], rpy[0], c * omega[0] + s * omega[1], rpy[1],
                     -s * omega[0] + c * omega[1]])


def trunk_acceleration(rot: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(z, roll, pitch) accelerations of the trunk (world_R_base ``rot``) for generalized
    accelerations ``a``: the world vertical (classical) acceleration [m/s^2] and the
    base-frame angular accelerations about x and y [rad/s^2]."""
    omega, lin = v[3:6], v[:3]
    classical = a[:3] + np.array([omega[1] * lin[2] - omega[2] * lin[1],
                                  omega[2] * lin[0] - omega[0] * lin[2],
                                  omega[0] * lin[1] - omega[1] * lin[0]])
    return np.array([rot.dot(classical)[2], a[3], a[4]])


def trunk_pose(q: np.ndarray) -> pin.SE3:
    """World pose of a free-flyer root from q[:7] (xyz, quaternion xyzw)."""
    return pin.XYZQUATToSE3(q[:7])

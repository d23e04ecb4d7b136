"""The parts of ``qp_wbc`` that are not the allocator: its gains, the trunk reference, and
its terms (the floating-base dynamics, acceleration targets, swing-foot tasks).

Every term follows :mod:`wbc.qp.problem`: fixed dimensions, buffers written in place.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wbc.qp.contacts import FORCE_BLOCK, PointContact
from wbc.qp.problem import TickContext, VariableLayout


@dataclass(frozen=True)
class WholeBodyGains:
    """Weights and gains of ``qp_wbc`` (units: weights [-] unless noted).

    Attributes:
        tool_weight, trunk_weight, posture_weight: acceleration-task weights.
        force_weight: contact-force regularization [1/N^2]. effort_weight: [1/(N m)^2].
        trunk_kp, trunk_kd: trunk pose PD [1/s^2, 1/s].
        posture_kp, posture_kd: joint posture PD towards the start configuration.
        friction: mu of the QP's (inscribed) friction pyramid [-].
        min_normal_force, max_normal_force: per stance foot [N].
        swing_weight: weight of a swing foot's acceleration task [-].
    """

    tool_weight: float = 1.0
    trunk_weight: float = 1.0
    posture_weight: float = 1e-2
    force_weight: float = 1e-5
    effort_weight: float = 1e-6
    trunk_kp: float = 400.0
    trunk_kd: float = 40.0
    posture_kp: float = 100.0
    posture_kd: float = 20.0
    friction: float = 0.6
    min_normal_force: float = 10.0
    max_normal_force: float = 1500.0
    swing_weight: float = 10.0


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

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(dz, ddz, dddz) [m, m/s, m/s^2] and (roll, pitch, their rates, accels) [rad]."""
        w = 2.0 * math.pi * self.frequency
        s, c = math.sin(w * t), math.cos(w * t)
        height = self.height_amplitude * np.array([s, w * c, -w * w * s])
        angles = np.radians([self.roll_amplitude_deg, self.pitch_amplitude_deg])
        return height, angles * s, angles * (w * c), angles * (-w * w * s)


class ContactDynamicsEquality:
    """``M a + h = S^T tau + J_c^T f`` written ``[M, -S^T, -J_c^T] x = -h`` (nv rows)."""

    def __init__(self, layout: VariableLayout, selection: np.ndarray,
                 contacts: Sequence[PointContact], name: str = "dynamics") -> None:
        self.name, self.contacts = name, tuple(contacts)
        self._acc, self._f = layout.slice("a"), layout.slice(FORCE_BLOCK)
        self.dim = self._acc.stop - self._acc.start
        self._a = np.zeros((self.dim, layout.size))
        self._a[:, layout.slice("tau")] = -np.asarray(selection, float).T
        self._b = np.zeros(self.dim)

    def equality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """Rows of the controller model's equations of motion."""
        self._a[:, self._acc] = ctx.mass_matrix
        start = self._f.start
        for c in self.contacts:
            self._a[:, start + 3 * c.index:start + 3 * c.index + 3] = -ctx.kin.jacobian(c.frame).T
        np.negative(ctx.nonlinear_effects, out=self._b)
        return self._a, self._b


class AccelerationTargetTask:
    """``||a[indices] - target[indices]||^2`` with the target ``ctx.extras[key]`` (nv,)."""

    def __init__(self, layout: VariableLayout, indices: np.ndarray, key: str, weight: float,
                 name: str) -> None:
        self.name, self.key, self.weight = name, key, weight
        self._idx = np.asarray(indices, dtype=int)
        self.dim = len(self._idx)
        self.fixed_matrix = True  # A only selects accelerations
        self._a = np.zeros((self.dim, layout.size))
        self._a[np.arange(self.dim), layout.slice("a").start + self._idx] = 1.0

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A selects the accelerations; b is their reference."""
        return self._a, ctx.extras[self.key][self._idx]


class SwingFootTask:
    """``||J_c a + Jdot_c v - a_swing||^2`` for a swing foot (3 rows, world [m/s^2]); all
    zeros while the foot stands (the QP keeps its dimensions). ``a_swing`` comes from
    ``ctx.extras["swing_acceleration"]`` ({foot index: (3,)}, see :mod:`wbc.qp.stepping`)."""

    def __init__(self, layout: VariableLayout, contact: PointContact, weight: float) -> None:
        self.contact, self.weight, self.dim = contact, weight, 3
        self.name = f"swing[{contact.frame}]"
        self._acc = layout.slice("a")
        self._a = np.zeros((3, layout.size))
        self._b = np.zeros(3)

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A = J_c on the accelerations and b = a_swing - Jdot_c v in swing; zeros in stance."""
        target = ctx.extras.get("swing_acceleration", {}).get(self.contact.index)
        if self.contact.active or target is None:
            self._a.fill(0.0)
            self._b.fill(0.0)
        else:
            self._a[:, self._acc] = ctx.kin.jacobian(self.contact.frame)
            np.subtract(target, ctx.kin.bias_acceleration(self.contact.frame), out=self._b)
        return self._a, self._b

"""The paper's robot for many parameter sets at once: closed-form dynamics as arrays.

A sweep steps hundreds of copies of the planar base + arm that differ only in their
parameters. :class:`PlanarArmBatch` holds one :class:`~robots.planar_arm.PlanarArmParams`
per case as arrays of shape (B,) and evaluates, for all B cases in one numpy expression:

* the forward dynamics a = M(q)^-1 (tau + tau_push - h(q, v)), with (paper eq. 1,
  corrected; docs/architecture.md, "The paper's robot")

      M = [[m_b + m_a + m_o, -c sin(theta)], [-c sin(theta), I_c + (m_a l_a^2 + m_o) l^2]]
      h = [-c cos(theta) thetadot^2, c g cos(theta)],   c = (m_a l_a + m_o) l,

  and a world-x push f_x on the base entering as tau_push = [f_x, 0];
* the tip's kinematics (x_e = x_b + l cos(theta), z_e = l sin(theta)), its velocity and
  Jacobian along the task axes (x, z).

These are the same equations Pinocchio evaluates on the model that
:func:`~robots.planar_arm.build_planar_arm_model` builds (a test compares ABA, the frame
placement, velocity and Jacobian to 1e-12 over random states and parameters); they are
written out because Pinocchio's algorithms take one model at a time, and stepping B models
from Python costs B Python calls per integrator stage.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robots.planar_arm import PlanarArmParams


class PlanarArmBatch:
    """B planar base + arm robots with their own parameters (arrays of shape (B,)).

    State arrays are q, v of shape (B, 2): [x_b [m], theta [rad]] and their rates.
    """

    def __init__(self, params: Sequence[PlanarArmParams]) -> None:
        def column(name: str) -> np.ndarray:
            return np.array([getattr(p, name) for p in params], float)

        self.size = len(params)
        m_b, m_a, m_o = column("base_mass"), column("arm_mass"), column("object_mass")
        length, ratio, gravity = column("arm_length"), column("arm_com_ratio"), column("gravity")
        self.arm_length = length
        self._m11 = m_b + m_a + m_o
        self._c = (m_a * ratio + m_o) * length
        self._m22 = m_a * length**2 / 12.0 + (m_a * ratio**2 + m_o) * length**2
        self._cg = self._c * gravity
        self._m11_m22 = self._m11 * self._m22

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                     push_x: np.ndarray | None = None) -> np.ndarray:
        """Joint accelerations (B, 2) for generalized efforts ``tau`` (B, 2) [N, N m] and
        a world-x force on the base ``push_x`` (B,) [N] (None: no push)."""
        theta, rate = q[:, 1], v[:, 1]
        cos = np.cos(theta)
        m12 = self._c * np.sin(theta)  # minus the coupling entry M12
        r1 = tau[:, 0] + self._c * cos * (rate * rate)
        if push_x is not None:
            r1 += push_x
        r2 = tau[:, 1] - self._cg * cos
        det = self._m11_m22 - m12 * m12
        out = np.empty_like(q)
        out[:, 0] = (self._m22 * r1 + m12 * r2) / det
        out[:, 1] = (self._m11 * r2 + m12 * r1) / det
        return out

    def tip(self, q: np.ndarray, v: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tip (frame ``ee``): world position (B, 3) [m], task velocity (x, z) (B, 2)
        [m/s] and task Jacobian d(x_e, z_e)/d(x_b, theta) (B, 2, 2)."""
        sin, cos = np.sin(q[:, 1]), np.cos(q[:, 1])
        l_sin, l_cos = self.arm_length * sin, self.arm_length * cos
        position = np.zeros((self.size, 3))
        position[:, 0] = q[:, 0] + l_cos
        position[:, 2] = l_sin
        jacobian = np.zeros((self.size, 2, 2))
        jacobian[:, 0, 0] = 1.0
        jacobian[:, 0, 1] = -l_sin
        jacobian[:, 1, 1] = l_cos
        velocity = np.einsum("bij,bj->bi", jacobian, v)
        return position, velocity, jacobian

"""A tool command carried along a walking robot's trunk path (``command.follow_path``).

The tool's world reference is the ramp command's (:class:`~scenarios.build.RampCommand`)
offset from the trunk's start position, moved along the trunk's planar path and turned
with its heading (:class:`~wbc.legged.velocity.PlacedPath`)::

    r(t) = (x_path, y_path, 0) + Rz(psi) (r_ramp(t) - (x0, y0, 0))
    rdot(t) = (vx_path, vy_path, 0) + psi_rate z x Rz(psi) (r_ramp - p0) + Rz(psi) rdot_ramp

with psi the path's turn since the start: a tool held ahead of a walking, turning trunk
stays ahead of it. On shaped ground (``[terrain]``) the command is also lifted by the
ground's height h under the path's point, as the trunk's reference is (its z rate
grad h . (vx, vy)). World frame, metres, seconds; 3-D tasks (x, y, z) only.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from robots.terrain import Ground, shaped
from wbc.legged.velocity import PlacedPath
from wbc.task_space import Reference


class _Ramp(Protocol):
    def __call__(self, t: float) -> Reference: ...

    def trajectory(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


class PathCommand:
    """``ramp`` carried along ``path`` (see the module docstring).

    Args:
        ramp: the world-frame command as if the trunk stood still.
        path: the trunk's path, placed where the trunk starts.
        ground: the ground's shape (None or flat: no lift).
    """

    def __init__(self, ramp: _Ramp, path: PlacedPath, ground: Ground | None = None) -> None:
        self.ramp, self.path = ramp, path
        self.ground = shaped(ground)
        self._origin = np.array([path.x0, path.y0, 0.0])

    def __call__(self, t: float) -> Reference:
        """Commanded position and velocity at time ``t`` [m, m/s]."""
        base = self.ramp(t)
        position, velocity = self._carry(float(t), base.position, base.velocity)
        return Reference(position, velocity)

    def trajectory(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Commanded positions and velocities at ``times`` [s], shapes (len(times), 3)."""
        positions, velocities = self.ramp.trajectory(times)
        out_p, out_v = np.empty_like(positions), np.empty_like(velocities)
        for j, t in enumerate(np.asarray(times, float)):
            out_p[j], out_v[j] = self._carry(float(t), positions[j], velocities[j])
        return out_p, out_v

    def _carry(self, t: float, position: np.ndarray, velocity: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        point = self.path.at(t)
        turn = point.yaw - self.path.yaw0
        c, s = math.cos(turn), math.sin(turn)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        arm = rz @ (np.asarray(position, float) - self._origin)
        carried = np.array([point.x, point.y, 0.0]) + arm
        spin = point.yaw_rate * np.array([-arm[1], arm[0], 0.0])  # psi_rate z x arm
        rate = np.array([point.vx, point.vy, 0.0]) + spin + rz @ velocity
        if self.ground is not None:
            h, hx, hy = self.ground.height_gradient(np.array(point.x), np.array(point.y))
            carried[2] += float(h)
            rate[2] += float(hx) * point.vx + float(hy) * point.vy
        return carried, rate

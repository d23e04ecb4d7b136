"""The trunk's reference over shaped ground: height, roll and pitch from the footprint.

On a slope or rough ground the trunk keeps its start height above the ground under its
feet and leans with it. At time t the four nominal footholds of a trunk on its path
(:meth:`~wbc.legged.stepping.Stepper.nominal_feet`) give four ground heights; the plane
fitted to them by least squares, in the path's heading frame (x forward, y left, about
the trunk's reference point), gives

    dz = the plane's height at the trunk's (x, y),
    pitch = -atan(plane's rise forward),   roll = atan(plane's rise to the left),

which are added to the sway's offsets (:class:`~wbc.legged.trunk.TrunkSway`: the same
tuple, in the same frame: roll and pitch about the turned start frame's axes). Their
rates and accelerations are central differences in time (step :data:`DIFFERENCE_STEP_S`;
the footprint moves smoothly along the path, so they are accurate to about 1e-6 of the
value). On flat ground none of this runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from robots.terrain import Ground

DIFFERENCE_STEP_S = 2e-3
"""Time step of the central differences [s]."""

Footprint = Callable[[float], "list[tuple[float, float]] | None"]
"""t [s] -> the nominal footholds (x, y) [m, world], or None before the gait has started."""


class TerrainFollow:
    """Offsets of the trunk's reference on ``ground`` (module docstring).

    Args:
        ground: the ground's shape.
        footprint: the nominal footholds at time t.
        path: t -> (x, y [m], heading [rad]) of the trunk's reference point.
    """

    still = False

    def __init__(self, ground: Ground, footprint: Footprint,
                 path: Callable[[float], tuple[float, float, float]]) -> None:
        self.ground, self.footprint, self.path = ground, footprint, path
        self._last: tuple[float, tuple] | None = None  # (t, at(t)): a tick asks twice

    def offsets(self, t: float) -> np.ndarray:
        """(dz [m], roll, pitch [rad]) at time t: the plane through the footholds."""
        feet = self.footprint(t)
        if feet is None:
            return np.zeros(3)
        x, y, heading = self.path(t)
        c, s = math.cos(heading), math.sin(heading)
        points = np.asarray(feet, float) - (x, y)
        forward = c * points[:, 0] + s * points[:, 1]
        left = -s * points[:, 0] + c * points[:, 1]
        heights = self.ground.height(points[:, 0] + x, points[:, 1] + y)
        design = np.column_stack([np.ones(len(forward)), forward, left])
        height, rise_forward, rise_left = np.linalg.lstsq(design, heights, rcond=None)[0]
        return np.array([height, math.atan(rise_left), -math.atan(rise_forward)])

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(dz, its rate, its acceleration) [m, m/s, m/s^2] and (roll, pitch), their rates
        and accelerations [rad, rad/s, rad/s^2]: :meth:`TrunkSway.at`'s tuple."""
        if self._last is not None and self._last[0] == t:
            return self._last[1]
        h = DIFFERENCE_STEP_S
        before, now, after = self.offsets(t - h), self.offsets(t), self.offsets(t + h)
        rate = (after - before) / (2.0 * h)
        accel = (after - 2.0 * now + before) / (h * h)
        out = (np.array([now[0], rate[0], accel[0]]), now[1:], rate[1:], accel[1:])
        self._last = (t, out)
        return out


class SwayOnTerrain:
    """A :class:`~wbc.legged.trunk.TrunkSway` plus a :class:`TerrainFollow`: their offsets
    added (what :class:`~wbc.legged.trunk.TrunkTracker` reads as its sway)."""

    still = False

    def __init__(self, sway, terrain: TerrainFollow) -> None:
        self.sway, self.terrain = sway, terrain

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The sum of both offsets at time t."""
        return tuple(a + b for a, b in zip(self.sway.at(t), self.terrain.at(t), strict=True))

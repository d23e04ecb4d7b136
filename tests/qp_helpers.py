"""Shared helpers of the QP tests: random states of the paper's robot."""

from __future__ import annotations

import numpy as np

from robots.kinematics import Kinematics
from robots.planar_arm import configuration
from robots.robot import Robot


def state(robot: Robot, theta_deg: float, x_b: float = 0.0, v: tuple[float, float] = (0.0, 0.0)
          ) -> tuple[np.ndarray, np.ndarray, Kinematics]:
    """(q, v, kinematics) of the planar arm at the given joint state."""
    q = configuration(x_b, np.deg2rad(theta_deg))
    v_arr = np.asarray(v, float)
    return q, v_arr, robot.kinematics(q, v_arr)


def random_states(robot: Robot, count: int, seed: int = 0):
    """``count`` random (q, v, kin, F) with theta in (-80, 80) deg and |F| up to ~200 N."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q, v, kin = state(robot, rng.uniform(-80, 80), rng.uniform(-0.5, 0.5),
                          tuple(rng.uniform(-1.0, 1.0, 2)))
        yield q, v, kin, rng.uniform(-200.0, 200.0, 2)

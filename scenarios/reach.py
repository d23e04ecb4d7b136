"""Is a command reachable? Checked before a run, on the robot's own Pinocchio model.

The tool must reach the end of the command ``start + delta`` with the base held where it
starts (a rail robot may use its rail; a legged robot's trunk and feet stay put): a
damped least-squares inverse kinematics on the manipulator joints (the joints that move
the tool, without a free-flyer root) within their position limits. A target it cannot
bring within :data:`REACH_TOLERANCE_M` is out of reach.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robots.robot import Robot
from scenarios.schema import ScenarioError

REACH_TOLERANCE_M = 0.005
"""A command end the IK cannot bring the tool within this distance of is out of reach [m]."""
MIN_SINGULAR_VALUE = 0.02
"""The task Jacobian's smallest singular value at the start and the end must exceed this
[m/rad]: closer to a singularity the Cartesian controllers lose an axis."""


def solve_reach(robot: Robot, q0: np.ndarray, target: np.ndarray, iterations: int = 200
                ) -> tuple[np.ndarray, float]:
    """(q, residual [m]) of a damped least-squares IK from ``q0`` towards ``target``."""
    model = robot.model
    columns = robot.manipulator
    q = np.asarray(q0, float).copy()
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    residual = np.inf
    for _ in range(iterations):
        task = robot.task_kinematics(q, robot.zero_v)
        error = target - task.position
        residual = float(np.linalg.norm(error))
        if residual < 1e-6:
            break
        jac = task.jacobian[:, columns]
        step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(len(error)), error)
        dv = np.zeros(model.nv)
        dv[columns] = np.clip(step, -0.2, 0.2)
        q = pin.integrate(model, q, dv)
        q = np.where(np.isfinite(lower) & (np.abs(lower) < 1e10), np.maximum(q, lower), q)
        q = np.where(np.isfinite(upper) & (np.abs(upper) < 1e10), np.minimum(q, upper), q)
    return q, residual


def check_reach(robot: Robot, q0: np.ndarray, delta: np.ndarray,
                reported: np.ndarray | None = None,
                pose: tuple[str, object] = ("robot.keyframe", None)) -> None:
    """Raise ScenarioError (``command.delta``) when start + delta is out of reach.

    ``reported``: the value of ``command.delta`` to name in the error when ``delta`` is
    relative to a moving trunk (default: ``delta``). ``pose``: the key and value that
    chose the start pose (named when the start is singular)."""
    reported = delta if reported is None else reported
    start = robot.task_kinematics(q0, robot.zero_v)
    _check_singular(robot, start.jacobian, f"the start ({pose[0]})", *pose)
    target = start.position + delta
    q_end, residual = solve_reach(robot, q0, target)
    if residual > REACH_TOLERANCE_M:
        raise ScenarioError("command.delta", reported.tolist(),
                            f"ends at {np.round(target, 4).tolist()} m, out of reach of "
                            f"the tool of {robot.name!r} with its base held (closest "
                            f"{1e3 * residual:.0f} mm away)")
    end = robot.task_kinematics(q_end, robot.zero_v)
    _check_singular(robot, end.jacobian, "the end of the command", "command.delta",
                    reported.tolist())


def _check_singular(robot: Robot, jacobian: np.ndarray, where: str, key: str,
                    value: object) -> None:
    columns = robot.manipulator
    smallest = float(np.linalg.svd(jacobian[:, columns], compute_uv=False)[-1])
    if smallest < MIN_SINGULAR_VALUE:
        raise ScenarioError(key, value, f"puts the tool near a singularity at {where} "
                            f"(smallest singular value {smallest:.3g} < {MIN_SINGULAR_VALUE})")

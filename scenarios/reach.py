"""Is a command reachable? Checked before a run, on the robot's own Pinocchio model.

The tool must reach the end of the command ``start + delta`` with the base held where it
starts (a rail robot may use its rail; a legged robot's trunk and feet stay put): a
damped least-squares inverse kinematics on the manipulator joints (the joints that move
the tool, without a free-flyer root) within their position limits. A tool on the trunk
of a robot without an arm moves the trunk with every joint, the feet held where they
stand. A target it cannot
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
    # a tool on the trunk moves the trunk, and the legs with it, its feet held
    columns = np.arange(model.nv) if robot.tool_on_trunk else robot.manipulator
    feet = robot.contact_frame_ids if robot.tool_on_trunk else ()
    q = np.asarray(q0, float).copy()
    data = model.createData()  # (robot.data belongs to its kinematics passes)
    feet_start = _feet_positions(model, data, q, feet)
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    residual = np.inf
    for _ in range(iterations):
        task = robot.task_kinematics(q, robot.zero_v)
        error = target - task.position
        residual = float(np.linalg.norm(error))
        feet_error = feet_start - _feet_positions(model, data, q, feet)
        if residual < 1e-6 and not np.any(np.abs(feet_error) > 1e-6):
            break
        jac = np.vstack([task.jacobian[:, columns]]
                        + [_foot_jacobian(model, data, q, f)[:, columns] for f in feet])
        error = np.concatenate([error, feet_error.ravel()])
        step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(len(error)), error)
        dv = np.zeros(model.nv)
        dv[columns] = np.clip(step, -0.2, 0.2)
        q = pin.integrate(model, q, dv)
        q = np.where(np.isfinite(lower) & (np.abs(lower) < 1e10), np.maximum(q, lower), q)
        q = np.where(np.isfinite(upper) & (np.abs(upper) < 1e10), np.minimum(q, upper), q)
    if feet:  # a foot the legs cannot keep in place makes the target out of reach too
        residual = max(residual, float(np.abs(
            feet_start - _feet_positions(model, data, q, feet)).max()))
    return q, residual


def _feet_positions(model: pin.Model, data: pin.Data, q: np.ndarray,
                    feet: tuple[int, ...]) -> np.ndarray:
    """The world positions (len(feet), 3) of the frames ``feet`` at ``q`` [m]."""
    if not feet:
        return np.zeros((0, 3))
    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[f].translation for f in feet])


def _foot_jacobian(model: pin.Model, data: pin.Data, q: np.ndarray, frame: int
                   ) -> np.ndarray:
    """The frame's translation Jacobian (3, nv), world axes."""
    return pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:3]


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

"""The scenario's robots: the true plant's model and the controllers' own.

One place turns ``[robot]``, ``[plant]`` and the model errors of ``[controller]`` into
:class:`~robots.robot.Robot` objects and the start configuration, so the runner, the
checks, the sweeps and the benchmarks build the same robots. URDF robots are built once
per (description, masses, gravity, limits) and copied with their own ``pin.Data`` for
each run (runs never share buffers).
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache
from typing import Any

import numpy as np
import pinocchio as pin

from robots.library import PRESETS
from robots.planar_arm import PlanarArmParams, configuration, planar_arm
from robots.robot import AXIS_NAMES, Robot
from robots.urdf import UrdfRobotSpec, build_urdf_robot
from scenarios.config import Scenario


def plant_params(s: Scenario) -> PlanarArmParams:
    """The true planar robot's parameters."""
    p = s.plant
    return PlanarArmParams(base_mass=p.base_mass, arm_mass=p.arm_mass, arm_length=p.arm_length,
                           arm_com_ratio=p.arm_com_ratio, object_mass=p.object_mass,
                           gravity=p.gravity)


def controller_params(s: Scenario) -> PlanarArmParams:
    """The controllers' planar model: the plant's kinematics with the expected object mass
    and the configured base/arm mass and gravity errors."""
    p, c = plant_params(s), s.controller
    scale = 1.0 + c.model_mass_error
    return PlanarArmParams(base_mass=p.base_mass * scale, arm_mass=p.arm_mass * scale,
                           arm_length=p.arm_length, arm_com_ratio=p.arm_com_ratio,
                           object_mass=c.expected_mass,
                           gravity=p.gravity * (1.0 + c.model_gravity_error))


def robot_spec(s: Scenario) -> UrdfRobotSpec:
    """The URDF description: the preset (if any) with every key the file gives replaced."""
    r = s.robot
    base = PRESETS[r.preset] if r.preset is not None else UrdfRobotSpec(
        name=r.urdf or "urdf", urdf=r.urdf or "")
    changes = {}
    for key in ("urdf", "srdf", "keyframe", "root_joint", "tool_frame"):
        if getattr(r, key) is not None:
            changes[key] = getattr(r, key)
    for key in ("tool_offset", "contact_frames", "locked_joints", "sole"):
        if getattr(r, key) is not None:
            changes[key] = tuple(getattr(r, key))
    if r.task_axes is not None:
        changes["task_axes"] = tuple(AXIS_NAMES.index(a) for a in r.task_axes)
    if r.start_joints is not None:
        changes["start_joints"] = tuple(r.start_joints.items())
    if r.start_trunk is not None:
        changes["start_trunk"] = tuple(r.start_trunk)
    spec = replace(base, **changes)
    if r.stance_height == "strongest":
        return replace(spec, stance_height=strongest_height(spec))
    if r.stance_height is not None:
        return replace(spec, stance_height=float(r.stance_height))
    return spec


@lru_cache(maxsize=16)
def strongest_height(spec: UrdfRobotSpec) -> float:
    """The trunk height [m] of ``robot.stance_height = "strongest"`` for ``spec``
    (:func:`wbc.legged.load_bound.strongest_stance`), found on the model as the URDF gives
    it (no object, load or mass error): the plant and the controllers start alike."""
    from wbc.legged.load_bound import strongest_stance

    robot, q0 = build_urdf_robot(spec, 0.0)
    return strongest_stance(robot, q0).height


@lru_cache(maxsize=16)
def _urdf_robot(spec: UrdfRobotSpec, object_mass: float, mass_scale: float, gravity: float,
                effort_limit: tuple[float, ...] | None, trunk_load: float = 0.0
                ) -> tuple[Robot, np.ndarray]:
    limit = None if effort_limit is None else np.asarray(effort_limit, float)
    return build_urdf_robot(spec, object_mass, mass_scale, gravity, limit, trunk_load)


def _fresh(robot: Robot) -> Robot:
    """A copy of a cached robot with its own pin.Data (runs never share buffers)."""
    return replace(robot)  # (every init field kept; a new pin.Data)


def limit_tuple(s: Scenario) -> tuple[float, ...] | None:
    """``plant.effort_limit`` as a tuple (hashable: a cache key), or None."""
    return None if s.plant.effort_limit is None else tuple(s.plant.effort_limit)


def plant_robot(s: Scenario) -> Robot:
    """The true robot (its object mass is ``plant.object_mass``)."""
    if s.robot.kind == "planar_arm":
        robot = planar_arm(plant_params(s))
        if s.plant.effort_limit is not None:
            robot = replace_limits(robot, s.plant.effort_limit)
        return robot
    robot, _ = _urdf_robot(robot_spec(s), s.plant.object_mass, 1.0, s.plant.gravity,
                           limit_tuple(s), s.plant.trunk_load)
    return _fresh(robot)


def urdf_effort_limit(s: Scenario) -> np.ndarray:
    """The URDF's own actuator limits of the scenario's robot [N, N m] (what
    ``plant.effort_limit`` may lower, never raise)."""
    return _urdf_robot(robot_spec(s), s.plant.object_mass, 1.0, s.plant.gravity,
                       None)[0].effort_limit


def controller_robot(s: Scenario) -> Robot:
    """The controllers' own model: ``controller.expected_mass`` at the tool, the body
    masses and gravity off by ``controller.model_mass_error`` / ``model_gravity_error``."""
    if s.robot.kind == "planar_arm":
        return planar_arm(controller_params(s))
    c = s.controller
    robot, _ = _urdf_robot(robot_spec(s), c.expected_mass, 1.0 + c.model_mass_error,
                           s.plant.gravity * (1.0 + c.model_gravity_error), limit_tuple(s))
    return _fresh(robot)


def l1_design_mass(s: Scenario) -> float:
    """m_hat of the tool's L1 design [kg]: ``controller.expected_mass``, the object's mass;
    with the tool on the trunk of a robot without an arm
    (:attr:`~robots.robot.Robot.tool_on_trunk`), the mass of the controllers' whole model,
    the expected load included: the mass the tool force F then moves."""
    if s.robot.kind == "urdf":
        robot = controller_robot(s)
        if robot.tool_on_trunk:
            return float(pin.computeTotalMass(robot.model))
    return s.controller.expected_mass


def replace_limits(robot: Robot, limit: list[float]) -> Robot:
    """``robot`` with actuator limits ``limit`` (one per actuated joint) [N, N m]."""
    return replace(robot, effort_limit_override=np.asarray(limit, float))


def initial_configuration(s: Scenario) -> np.ndarray:
    """q0: [x_b, theta] [m, rad] for the planar robot; the (settled) keyframe otherwise."""
    if s.robot.kind == "planar_arm":
        return configuration(s.initial.base_x, math.radians(s.initial.theta_deg))
    _, q0 = _urdf_robot(robot_spec(s), s.plant.object_mass, 1.0, s.plant.gravity,
                        limit_tuple(s), s.plant.trunk_load)
    return q0.copy()


def task_dim(s: Scenario) -> int:
    """Number of task axes k of the scenario's robot."""
    if s.robot.kind == "planar_arm":
        return 2
    return len(robot_spec(s).task_axes)


def mujoco_options(s: Scenario) -> dict[str, Any]:
    """What the MuJoCo contact plant needs beyond the Pinocchio model: the URDF it loads
    and the angles [rad] of the joints locked in the Pinocchio model."""
    from robots.urdf import keyframe, load_model, resolve, root_body

    spec = robot_spec(s)
    full = load_model(spec)
    q = keyframe(full, spec)
    locked = {name: float(q[full.idx_qs[full.getJointId(name)]]) for name in spec.locked_joints}
    masses = {spec.tool_frame: (spec.tool_offset, s.plant.object_mass)}
    if s.plant.trunk_load > 0.0:
        masses[root_body(full)] = ((0.0, 0.0, 0.0), s.plant.trunk_load)
    return {"urdf": resolve(spec.urdf, "robot.urdf"), "locked_joints": locked,
            "point_masses": masses}

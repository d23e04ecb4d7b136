"""The checks before a run that need the robot model: shapes per task axis and actuator,
effort limits, reach, the legged options a robot can take, the allocators a scenario's
controllers name and the size of the log. Each raises one
:class:`~scenarios.schema.ScenarioError` naming the key the user gave.
:func:`~scenarios.build.load_scenario` runs :func:`check_robot`; a run, a sweep and a
report run :func:`~scenarios.build.check_runnable` on the controllers they were given,
which also builds their L1 designs and allocators.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from l1.errors import L1DesignError
from robots.errors import ConfigError
from robots.planar_arm import configuration, planar_arm
from robots.robot import Robot
from robots.terrain import make_ground
from robots.urdf import pose_key
from scenarios.config import Scenario
from scenarios.models import (
    controller_robot,
    initial_configuration,
    plant_params,
    plant_robot,
    robot_spec,
    urdf_effort_limit,
)
from scenarios.output import safe_stem
from scenarios.reach import check_reach
from scenarios.schema import ScenarioError
from scenarios.validation import split_controller_spec, value_at

if TYPE_CHECKING:
    from wbc.legged.trunk_loop import TrunkL1

_TRUNK_DESIGN_KEYS = {"a_m": "controller.trunk.a_m_block", "k": "controller.trunk.k",
                      "expected_mass": "controller.model_mass_error",
                      "adaptation_period": "controller.trunk.adaptation_period",
                      "control_period": "controller.control_period"}


def check_robot(s: Scenario) -> Robot:
    """Shapes per task axis and actuator, effort limits, reach; raises ScenarioError.
    Returns the plant's robot it checked."""
    try:
        robot = plant_robot(s)
        q0 = initial_configuration(s)
    except ScenarioError:
        raise
    except ConfigError as exc:  # a robot-layer error: name the scenario key
        key = exc.key if exc.key.startswith(("robot.", "plant.")) else f"robot.{exc.key}"
        raise ScenarioError(key, exc.value, exc.reason) from None
    k, na = robot.task_dim, robot.na
    c = s.controller
    if len(robot.manipulator) < k:
        raise ScenarioError("robot.locked_joints", s.robot.locked_joints,
                            f"leave {robot.name!r} {len(robot.manipulator)} joints to move its "
                            f"tool along {k} task axes {robot.axis_names}: unlock joints or "
                            "track fewer axes (robot.task_axes)")
    if len(s.command.delta) != k:
        raise ScenarioError("command.delta", s.command.delta, f"needs {k} entries, one per "
                            f"task axis {robot.axis_names} [m]")
    if c.kpd is not None and (len(c.kpd) != k or any(len(row) != 2 * k for row in c.kpd)):
        lengths = sorted({len(row) for row in c.kpd})
        got = "no rows" if not c.kpd else f"{len(c.kpd)} x {lengths[0]}" if len(
            lengths) == 1 else f"{len(c.kpd)} rows of {' and '.join(map(str, lengths))} numbers"
        raise ScenarioError("controller.kpd", c.kpd, f"must be a {k} x {2 * k} matrix "
                            f"({k} rows of {2 * k} numbers) on the interleaved error of axes "
                            f"{robot.axis_names}; got {got}")
    if s.plant.effort_limit is not None:
        if len(s.plant.effort_limit) != na:
            names = ", ".join(robot.actuated_joint_names)
            raise ScenarioError("plant.effort_limit", s.plant.effort_limit,
                                f"needs {na} entries, one per actuated joint ({names})")
        if s.robot.kind == "urdf":
            urdf = urdf_effort_limit(s)
            above = np.nonzero(np.asarray(s.plant.effort_limit) > urdf + 1e-9)[0]
            if above.size:
                i = int(above[0])
                raise ScenarioError(f"plant.effort_limit[{i}]", s.plant.effort_limit[i],
                                    f"exceeds the URDF's limit {urdf[i]:g} of "
                                    f"{robot.actuated_joint_names[i]} (it may only lower it)")
    check_log_size(s, robot)
    sway = [k for k in ("height_amplitude", "roll_amplitude_deg", "pitch_amplitude_deg",
                        "frequency") if getattr(s.trunk, k)]
    if sway and not robot.floating_base:
        raise ScenarioError(f"trunk.{sway[0]}", getattr(s.trunk, sway[0]),
                            f"sways a legged robot's trunk: {robot.name!r} has none")
    if s.plant.trunk_load > 0.0 and not robot.floating_base:
        raise ScenarioError("plant.trunk_load", s.plant.trunk_load,
                            f"needs a legged robot's trunk: {robot.name!r} has no free-flyer root")
    if robot.tool_on_trunk:
        _check_tool_on_trunk(s, robot)
    if s.controller.trunk.adaptive:
        trunk_loop(s, controller_robot(s), q0)  # the model the QP runs it on
    if s.gait.walking and not robot.contact_frames:
        raise ScenarioError("gait.kind", s.gait.kind, f"needs a legged robot: {robot.name!r} "
                            "has no contact frames")
    if s.gait.walking and robot.sole_frames:
        raise ScenarioError("gait.kind", s.gait.kind, "steps point feet: a robot on flat "
                            "soles (robot.sole) stands (gait.kind = 'stand'); the gaits do "
                            "not step soles")
    if s.gait.walking and len(robot.contact_frames) != 4:
        raise ScenarioError("robot.contact_frames", list(robot.contact_frames),
                            f"a {s.gait.kind} steps 4 feet (FL, FR, RL, RR order), not "
                            f"{len(robot.contact_frames)}")
    _check_terrain(s, robot, q0)
    if robot.floating_base and robot.contact_frames:
        _check_support(robot, q0)
        _check_min_normal_force(s, controller_robot(s))
    check_allocators(s, robot, s.controllers)  # the file's own list (a run's: check_runnable)
    walking = s.gait.walking and robot.floating_base
    if s.command.follow_path and not (walking and robot.task_dim == 3):
        raise ScenarioError("command.follow_path", True, "needs a walking legged robot "
                            "([gait] kind trot or crawl) and a 3-D tool task")
    if s.robot.kind == "planar_arm":
        check_effort_limits(s)
    else:
        # a walking trunk carries the tool: what the arm must reach is the command's end
        # relative to where the trunk reference has moved by then (none when the command
        # rides on the path)
        walked = (0.0, 0.0)
        if walking and not s.command.follow_path:
            point = s.gait.path.at(s.command.t_end)
            walked = (point.x, point.y)
        delta = np.asarray(s.command.delta, float)
        check_reach(robot, q0, delta - _planar(robot, *walked), reported=delta,
                    pose=pose_key(robot_spec(s)))
    return robot


def _check_terrain(s: Scenario, robot: Robot, q0: np.ndarray) -> None:
    """A shaped ground needs a legged robot, and its feet start on flat ground (z = 0,
    where the start pose is settled)."""
    if s.terrain.kind == "flat":
        return
    if not robot.contact_frames:
        raise ScenarioError("terrain.kind", s.terrain.kind, f"shapes the ground under a "
                            f"legged robot's feet: {robot.name!r} has no contact frames")
    kin = robot.kinematics(q0, np.zeros(robot.model.nv))
    feet = np.array([kin.position(f) for f in robot.contact_frames])
    rise = np.abs(make_ground(s.terrain).height(feet[:, 0], feet[:, 1]))
    if rise.max() > 1e-6:
        foot = robot.contact_frames[int(rise.argmax())]
        raise ScenarioError("terrain.start", s.terrain.start, f"puts {foot} (at x = "
                            f"{feet[rise.argmax(), 0]:.3f} m) on shaped ground at the start: "
                            "the robot starts on the flat ground z = 0, so begin the terrain "
                            "ahead of its feet")


LINE_WIDTH = 0.005
"""Feet whose ground positions spread less than this across their best-fit line [m] stand
on a line (the RMS distance from it)."""


def _check_support(robot: Robot, q0: np.ndarray) -> None:
    """A floating base stands on point feet only over the polygon they span: at least 3
    feet not on one line, with the centre of mass above the polygon (at the settled start
    pose, the plant's model: object and load included). Two soles of a humanoid as point
    contacts are a line: it tips about it (``robot.sole`` stands them on their corners)."""
    key, frames = "robot.contact_frames", list(robot.contact_frames)
    kin = robot.kinematics(q0, np.zeros(robot.model.nv))
    feet = np.array([kin.position(f)[:2] for f in frames])
    spread = np.linalg.svd(feet - feet.mean(axis=0), compute_uv=False)
    width = float(spread[1]) / math.sqrt(len(feet)) if len(feet) >= 3 else 0.0
    if width < LINE_WIDTH:
        noun = "foot" if len(feet) == 1 else "feet"
        what = (f"are {len(feet)} point {noun}, which span no polygon" if len(feet) < 3 else
                f"stand on a line at the start ({1e3 * width:.1f} mm across it)")
        raise ScenarioError(key, frames, f"{robot.name!r} would tip over: its contacts "
                            f"{what}; standing on point contacts needs at least 3 feet "
                            "around the centre of mass, not on one line; flat feet stand on "
                            "their soles' corners with robot.sole = [length, width] (m)")
    com = pin.centerOfMass(robot.model, robot.model.createData(), q0)[:2]
    margin = support_margin(feet, com)
    if margin <= 0.0:
        raise ScenarioError(key, frames, f"the centre of mass of {robot.name!r} at (x, y) = "
                            f"({com[0]:.3f}, {com[1]:.3f}) m lies {-1e3 * margin:.1f} mm "
                            "outside the polygon its feet span at the start (or on its edge): "
                            "it would tip over; give feet around it")


def support_margin(feet: np.ndarray, point: np.ndarray) -> float:
    """The distance [m] from ``point`` (2,) to the nearest edge of the convex polygon the
    ground positions ``feet`` (n, 2) span (n >= 3, not on one line): positive inside,
    negative outside (then the distance to the farthest edge line it is beyond)."""
    from scipy.spatial import ConvexHull

    equations = ConvexHull(feet).equations  # unit outward normals n and offsets c: n.p + c
    return -float(np.max(equations[:, :2].dot(point) + equations[:, 2]))


def _check_min_normal_force(s: Scenario, robot: Robot) -> None:
    """Refuse a least normal force per stance foot that the feet together would exceed the
    robot's weight with (the controllers' model's): the whole-body QP could then not hold
    it still on all of them, only push its trunk up (a 2.8 kg Solo 12 at the default 10 N
    a foot: 40 N against 27 N)."""
    low = s.controller.wbc.min_normal_force
    feet = len(robot.sole_frames) or len(robot.contact_frames)  # (a sole's is the sole's)
    weight = float(pin.computeTotalMass(robot.model)) * s.plant.gravity
    if feet * low >= weight:
        share = weight / feet
        raise ScenarioError("controller.wbc.min_normal_force", low,
                            f"makes the {feet} feet of {robot.name!r} push with at least "
                            f"{feet * low:.3g} N, more than its {weight:.3g} N weight: the "
                            "whole-body QP cannot hold it still, only push its trunk up; "
                            f"give less than a foot's share of the weight, {share:.3g} N "
                            f"(e.g. {0.25 * share:.2g} N, a quarter of it)")


def _check_tool_on_trunk(s: Scenario, robot: Robot) -> None:
    """The tool task on the trunk owns its position: refuse a second loop on it."""
    why = (f"acts on the trunk's height, which the tool task already tracks with its L1 "
           f"loop (robot.tool_frame = {robot_spec(s).tool_frame!r} is on the trunk of "
           f"{robot.name!r})")
    if s.controller.trunk.adaptive:
        raise ScenarioError("controller.trunk.adaptive", True, why + ": leave it false")
    if s.trunk.height_amplitude:
        raise ScenarioError("trunk.height_amplitude", s.trunk.height_amplitude,
                            why + ": command the height with command.delta instead")


def _planar(robot: Robot, dx: float, dy: float) -> np.ndarray:
    """A task vector (k entries, one per task axis) with (dx, dy) [m] on the world x and y
    axes and zero on the others (those of them that are task axes)."""
    offset = np.zeros(robot.task_dim)
    for axis, distance in ((0, dx), (1, dy)):
        if axis in robot.task_axes:
            offset[list(robot.task_axes).index(axis)] = distance
    return offset


def trunk_loop(s: Scenario, robot: Robot, q0: np.ndarray) -> TrunkL1:
    """The trunk's L1 loop of ``controller.trunk`` as the whole-body QP builds it: on the
    composite inertias of ``robot`` along z, roll and pitch at ``q0`` [kg, kg m^2];
    :class:`ScenarioError` naming the ``controller.trunk`` key a design error comes from."""
    from wbc.legged.trunk_loop import TrunkL1  # noqa: F811 - the QP layer loads on use

    if not robot.floating_base:
        raise ScenarioError("controller.trunk.adaptive", True,
                            f"needs a legged robot's trunk: {robot.name!r} has none")
    inertia = np.diag(robot.mass_matrix(q0))[2:5]
    try:
        return TrunkL1(inertia, s.controller.wbc.trunk_kp, s.controller.wbc.trunk_kd,
                       s.controller.trunk, s.controller.control_period)
    except L1DesignError as exc:  # name the key the user set, and the value they gave
        key = _TRUNK_DESIGN_KEYS.get(exc.key)
        if key is None:
            raise
        reason = exc.reason.replace("all eigenvalues",
                                    "every eigenvalue of A_m = blockdiag(a_m_block, ...)")
        if exc.key == "expected_mass":  # the loop's "masses" are the trunk's inertias
            reason = (f"makes the trunk loop's inertias (z, roll, pitch) {exc.value!r} "
                      f"[kg, kg m^2]: {reason}")
        raise ScenarioError(key, value_at(s, key), reason) from None


MAX_LOG_BYTES = 2 << 30
"""A run whose logs would exceed this [bytes] (per controller) is refused before it starts."""


def check_log_size(s: Scenario, robot: Robot) -> None:
    """Refuse a run whose per-step logs cannot fit in memory (see :data:`MAX_LOG_BYTES`)."""
    k, nc = robot.task_dim, len(robot.contact_frames)
    floats = 1 + robot.model.nq + robot.model.nv + 11 * k + robot.na + 6
    if nc:
        floats += 5 * nc + 6
    steps = s.duration / s.controller.control_period
    size = steps * floats * 8
    if size > MAX_LOG_BYTES:
        raise ScenarioError("duration", s.duration, f"would log {size / 2**30:.1f} GiB per "
                            f"controller ({steps:.3g} steps of {robot.name!r}); at most "
                            f"{MAX_LOG_BYTES / 2**30:.0f} GiB: shorten the run or lengthen "
                            "controller.control_period")


def check_effort_limits(s: Scenario) -> None:
    """Reject ``plant.effort_limit`` below the true gravity load of a hold (planar robot).

    The holds at the start and at the end of the command must be feasible: the limit
    must exceed |g(q)| of the TRUE plant (its object mass) at both configurations.
    """
    if s.plant.effort_limit is None or s.robot.kind != "planar_arm":
        return
    params = plant_params(s)
    robot = planar_arm(params)
    limit = np.asarray(s.plant.effort_limit, float)
    start = initial_configuration(s)
    z_end = params.arm_length * math.sin(start[1]) + s.command.delta[1]
    end = configuration(0.0, math.asin(z_end / params.arm_length))
    for label, q in (("start", start), ("end", end)):
        load = np.abs(robot.gravity(q))
        if np.any(load >= limit):
            raise ScenarioError(
                "plant.effort_limit", s.plant.effort_limit,
                f"is below the gravity load at rest at the {label} of the command "
                f"(theta = {math.degrees(q[1]):.1f} deg needs [{load[0]:.1f} N, "
                f"{load[1]:.1f} N m] with the {params.object_mass} kg object)")


def spec_key(key: str, i: int) -> str:
    """Where the i-th controller spec came from, for messages: ``controllers[i]`` in a
    scenario or sweep file, the flag itself (``--controller``) on the command line."""
    return f"{key}[{i}]" if key == "controllers" else key


def check_unique(controllers: list[str] | tuple[str, ...], key: str = "controllers") -> None:
    """Every controller of a run must be named once, and their log files
    (:func:`~scenarios.output.safe_stem`) must differ: two plug-ins of the same class in
    files of the same name in two folders would write one file over the other."""
    stems: dict[str, str] = {}
    for i, spec in enumerate(controllers):
        where = spec_key(key, i)
        stem = safe_stem(spec)
        if spec in stems.values():
            raise ScenarioError(where, spec, "is named twice (a run simulates each "
                                "controller once)")
        if stem in stems:
            raise ScenarioError(where, spec, f"would write its log {stem}.npz over that of "
                                f"{stems[stem]!r}: rename the plug-in's file or class")
        stems[stem] = spec


FIXED_BASE_ALLOCATORS = ("jt", "qp_force", "qp_dynamics")
"""Allocators that cannot balance a floating base on its feet (they have no contacts)."""


def check_allocators(s: Scenario, robot: Robot, controllers: list[str] | tuple[str, ...],
                     key: str = "controllers") -> None:
    """Each controller's allocator (its ``@ALLOCATOR`` or ``controller.allocator``) must
    suit the robot: no fixed-base allocator on a floating base, and ``qp_wbc`` (which owns
    the contact switching) for a walking gait. :func:`check_robot` checks the file's
    ``controllers`` (a scenario must run as written), :func:`check_runnable` those of the
    run (``--controller`` specs)."""
    for i, spec in enumerate(controllers):
        own = split_controller_spec(spec)[1]
        alloc = own or s.controller.allocator
        where = spec_key(key, i) if own else "controller.allocator"
        if robot.floating_base and alloc in FIXED_BASE_ALLOCATORS:
            raise ScenarioError(where, spec if own else alloc,
                                f"cannot balance the floating-base robot {robot.name!r} on "
                                "its feet; use 'qp_wbc' (the whole-body QP with contacts)")
        if s.gait.walking and alloc != "qp_wbc":
            raise ScenarioError(where, spec if own else alloc,
                                "must use 'qp_wbc' for a walking gait (it owns the contact "
                                "switching)")

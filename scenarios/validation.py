"""Semantic checks of a scenario: ranges and consistency beyond the schema's types.

:func:`validate` runs on every loaded scenario (``scenarios.files.read_scenario``);
:func:`check_controller_spec` and :func:`split_controller_spec` read ``NAME@ALLOCATOR``
run specs. Each failure is one :class:`~scenarios.schema.ScenarioError` naming the key.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import TYPE_CHECKING, Any

from robots.errors import close_matches
from scenarios.schema import ScenarioError

if TYPE_CHECKING:
    from scenarios.config import RobotConfig, Scenario

ROBOT_KINDS = ("planar_arm", "urdf")
CONTACT_PLANTS = ("pinocchio", "mujoco")
CONTROLLERS = ("pd", "l1", "l1pd", "l1pd_ff")
"""Task-space controller names. A run spec ``NAME@ALLOCATOR`` (e.g. ``l1pd@qp_force``)
runs controller NAME with that allocator instead of ``controller.allocator``."""
FILTERS = ("integrator", "second_order")
MAX_ARM_ANGLE_DEG = 80.0
"""Commands must keep |theta| below this: the arm is singular when vertical (90 deg)."""

def _positive(key: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ScenarioError(key, value, "must be positive")


def _non_negative(key: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ScenarioError(key, value, "must be zero or positive")


MAX_STEPS = 10_000_000
"""At most this many control steps per run (duration / control_period)."""
MAX_SUBSTEPS = 100
"""At most this many plant integration steps per control period."""
MAX_SEED = 2**63 - 1
"""Seeds must fit a signed 64-bit integer (what the sweep row writer stores)."""
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
"""A scenario ``name`` becomes a folder and file name: no path, no leading dot."""


def check_name(key: str, name: object, where: str = "") -> str:
    """``name`` if it is a plain file name (:data:`NAME_PATTERN`), else ScenarioError on
    ``key``: every name read from a file (a scenario's, a run log's) is checked by this
    before it becomes part of a path. ``where`` says which file it came from."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        purpose = "" if where else ": it names the output folder and files"
        raise ScenarioError(key, name, f"{where}must be a plain file name (letters, digits, "
                            "'.', '_', '-'; at most 100 characters; no path, no leading "
                            f"dot){purpose}")
    return name


BOUNDS: dict[str, tuple[float, float]] = {
    "duration": (0.0, 1e5),
    "initial.base_x": (-100.0, 100.0),
    "initial.theta_deg": (-360.0, 360.0),
    "plant.object_mass": (0.0, 1e4),
    "plant.base_mass": (0.0, 1e4),
    "plant.arm_mass": (0.0, 1e4),
    "plant.arm_length": (0.0, 100.0),
    "plant.gravity": (0.0, 1e3),
    "plant.friction": (0.0, 10.0),
    "plant.trunk_load": (0.0, 200.0),
    "controller.expected_mass": (0.0, 1e4),
    "controller.control_period": (1e-6, 1.0),
    "controller.l1.k": (0.0, 1e6),
    "controller.l1.adaptation_period": (1e-6, 10.0),
    "disturbance.amplitude": (0.0, 1e6),
    "disturbance.frequency": (0.0, 1e4),
    "disturbance.step_amplitude": (-1e6, 1e6),
    "disturbance.step_time": (0.0, 1e5),
    "disturbance.pulse_amplitude": (-1e6, 1e6),
    "disturbance.pulse_time": (0.0, 1e5),
    "disturbance.pulse_duration": (0.0, 1e5),
    "noise.position_std": (0.0, 1.0),
    "noise.velocity_std": (0.0, 100.0),
    "command.t_start": (0.0, 1e5),
    "command.t_end": (0.0, 1e5),
    "controller.model_mass_error": (-1.0, 10.0),
    "controller.model_gravity_error": (-1.0, 10.0),
    "controller.wbc.tool_weight": (0.0, 1e6),
    "controller.wbc.trunk_weight": (0.0, 1e6),
    "controller.wbc.posture_weight": (0.0, 1e6),
    "controller.wbc.force_weight": (0.0, 1e6),
    "controller.wbc.effort_weight": (0.0, 1e6),
    "controller.wbc.swing_weight": (0.0, 1e6),
    "controller.wbc.trunk_kp": (0.0, 1e5),
    "controller.wbc.trunk_kd": (0.0, 1e4),
    "controller.wbc.posture_kp": (0.0, 1e5),
    "controller.wbc.posture_kd": (0.0, 1e4),
    "controller.wbc.friction": (0.0, 10.0),
    "controller.wbc.min_normal_force": (0.0, 1e5),
    "controller.wbc.max_normal_force": (0.0, 1e5),
    "controller.trunk.k": (0.0, 1e6),
    "controller.trunk.adaptation_period": (1e-6, 10.0),
    "trunk.frequency": (0.0, 100.0),
    "gait.start_time": (0.0, 1e5),
    "gait.swing_kp": (0.0, 1e5),
    "gait.swing_kd": (0.0, 1e4),
}
"""Closed ranges of numeric keys (units as in the key's docstring): beyond them a double
cannot resolve the task, the QP's weights span more than its solver resolves (a weight
of 1e50 left ProxSuite iterating for minutes), or the value is not physical for these
robots. Every float key has an upper bound here or in its table's own check (a test)."""
MAX_TOOL_OFFSET_M = 2.0
"""|robot.tool_offset| entries above this [m] are refused (a tool point, not a boom)."""
MAX_START_TRUNK = 1e4
"""Largest |entry| of ``robot.start_trunk`` [m, rad]."""
MAX_STANCE_HEIGHT_M = 10.0
"""Largest ``robot.stance_height`` [m] (the legs' reach refuses far less)."""
MAX_SOLE_M = 1.0
"""Largest ``robot.sole`` length or width [m] (a foot, not a platform)."""
MAX_DELTA_M = 10.0
"""|command.delta| entries above this [m] are refused (no robot here reaches that far)."""
MAX_OMEGA = 1e3
"""Upper end allowed for ``controller.l1.omega_range``."""
MAX_FILTER_BANDWIDTH = 1e4
"""Largest ``controller.l1.filter_bandwidth`` [rad/s] (far above any control rate here)."""


ENTRY_BOUNDS: dict[str, float] = {
    "plant.effort_limit": 1e6,
    "disturbance.direction": 1e6,
    "controller.kpd": 1e8,
    "controller.l1.a_m_block": 1e6,
    "controller.trunk.a_m_block": 1e6,
}
"""Largest |entry| of list-valued keys [their units] (the other list keys have ranges of
their own: command.delta, omega_range, tool_offset, the MPC weights)."""


def _check_entries(s: Scenario) -> None:
    """Every entry of the keys in :data:`ENTRY_BOUNDS` within its bound."""
    for key, bound in ENTRY_BOUNDS.items():
        value = value_at(s, key)
        rows = value if value and isinstance(value[0], list) else [value or []]
        for i, row in enumerate(rows):
            for j, x in enumerate(row):
                if isinstance(x, int | float) and not abs(x) <= bound:
                    where = f"{key}[{i}][{j}]" if rows is value else f"{key}[{j}]"
                    raise ScenarioError(where, x, f"must satisfy |entry| <= {bound:g}")


def value_at(s: Scenario, key: str) -> Any:
    """The value of dotted ``key`` (e.g. ``"controller.l1.k"``) in scenario ``s``."""
    node: Any = s
    for part in key.split("."):
        node = getattr(node, part)
    return node


def _finite_numbers(node: Any, prefix: str = "") -> None:
    """Every number anywhere in the scenario must be finite."""
    if dataclasses.is_dataclass(node):
        for f in dataclasses.fields(node):
            _finite_numbers(getattr(node, f.name), f"{prefix}.{f.name}" if prefix else f.name)
    elif isinstance(node, list):
        for i, item in enumerate(node):
            _finite_numbers(item, f"{prefix}[{i}]")
    elif isinstance(node, float) and not math.isfinite(node):
        raise ScenarioError(prefix, node, "must be a finite number")


def validate(s: Scenario) -> None:
    """Range and consistency checks beyond types; raises :class:`ScenarioError`."""
    _finite_numbers(s)
    p, c, ctl = s.plant, s.command, s.controller
    for name in ("base_mass", "arm_mass", "arm_length", "object_mass", "gravity"):
        _positive(f"plant.{name}", getattr(p, name))
    if not 0.0 < p.arm_com_ratio <= 1.0:
        raise ScenarioError("plant.arm_com_ratio", p.arm_com_ratio, "must lie in (0, 1]")
    if p.integrator not in ("rk4", "semi_implicit_euler"):
        raise ScenarioError("plant.integrator", p.integrator, "must be 'rk4' or "
                            "'semi_implicit_euler'")
    if not 1 <= p.substeps <= MAX_SUBSTEPS:
        raise ScenarioError("plant.substeps", p.substeps, f"must lie in [1, {MAX_SUBSTEPS}]")
    if p.effort_limit is not None:
        for i, lim in enumerate(p.effort_limit):
            _positive(f"plant.effort_limit[{i}]", lim)
    if p.contact_model not in CONTACT_PLANTS:
        raise ScenarioError("plant.contact_model", p.contact_model,
                            f"must be one of {CONTACT_PLANTS}")
    _positive("plant.friction", p.friction)
    _non_negative("plant.trunk_load", p.trunk_load)
    _validate_robot_table(s.robot)
    direction = s.disturbance.direction
    if len(direction) != 3 or math.hypot(*direction) == 0.0:
        raise ScenarioError("disturbance.direction", direction, "must be a nonzero 3-vector")
    _positive("duration", s.duration)
    _positive("controller.expected_mass", ctl.expected_mass)
    _positive("controller.control_period", ctl.control_period)
    if ctl.control_period > s.duration:
        raise ScenarioError("controller.control_period", ctl.control_period,
                            f"is longer than duration = {s.duration}")
    steps = s.duration / ctl.control_period
    if steps > MAX_STEPS:
        raise ScenarioError("duration", s.duration, f"needs {steps:.3g} control steps; at most "
                            f"{MAX_STEPS:.0e} per run")
    for key, seed in (("noise.seed", s.noise.seed), ("faults.seed", s.faults.seed)):
        if not 0 <= seed <= MAX_SEED:
            raise ScenarioError(key, seed, "must lie in [0, 2**63 - 1]")
    check_name("name", s.name)
    for key, (low, high) in BOUNDS.items():
        node = value_at(s, key)
        if not low <= node <= high:
            raise ScenarioError(key, node, f"must lie in [{low:g}, {high:g}]")
    _check_entries(s)
    for i, d in enumerate(s.command.delta):
        if abs(d) > MAX_DELTA_M:
            raise ScenarioError(f"command.delta[{i}]", d, f"must satisfy |delta| <= "
                                f"{MAX_DELTA_M:g} m")
    if not s.controllers:
        raise ScenarioError("controllers", s.controllers, "must name at least one controller")
    for i, spec in enumerate(s.controllers):
        check_controller_spec(f"controllers[{i}]", spec)
    wbc = ctl.wbc
    for name in ("tool_weight", "trunk_weight", "posture_weight", "force_weight",
                 "effort_weight", "trunk_kp", "trunk_kd", "posture_kp", "posture_kd",
                 "min_normal_force", "swing_weight"):
        _non_negative(f"controller.wbc.{name}", getattr(wbc, name))
    _positive("controller.wbc.friction", wbc.friction)
    if not wbc.max_normal_force > wbc.min_normal_force:
        raise ScenarioError("controller.wbc.max_normal_force", wbc.max_normal_force,
                            f"must exceed min_normal_force = {wbc.min_normal_force}")
    tr = s.trunk
    for name in ("height_amplitude", "roll_amplitude_deg", "pitch_amplitude_deg",
                 "frequency"):
        _non_negative(f"trunk.{name}", getattr(tr, name))
    if tr.height_amplitude > 0.1:
        raise ScenarioError("trunk.height_amplitude", tr.height_amplitude,
                            "must be at most 0.1 m (the legs' range about the stance)")
    for name in ("roll_amplitude_deg", "pitch_amplitude_deg"):
        if getattr(tr, name) > 20.0:
            raise ScenarioError(f"trunk.{name}", getattr(tr, name), "must be at most 20 deg")
    s.gait.check()
    s.terrain.check()
    trunk_loop = ctl.trunk
    _positive("controller.trunk.k", trunk_loop.k)
    _positive("controller.trunk.adaptation_period", trunk_loop.adaptation_period)
    if trunk_loop.a_m_block is not None and (len(trunk_loop.a_m_block) != 2 or any(
            len(row) != 2 for row in trunk_loop.a_m_block)):
        raise ScenarioError("controller.trunk.a_m_block", trunk_loop.a_m_block,
                            "must be a 2 x 2 matrix")
    for name in ("start_time", "swing_kp", "swing_kd"):
        _non_negative(f"gait.{name}", getattr(s.gait, name))
    l1 = ctl.l1
    if len(l1.a_m_block) != 2 or any(len(row) != 2 for row in l1.a_m_block):
        raise ScenarioError("controller.l1.a_m_block", l1.a_m_block, "must be a 2 x 2 matrix")
    _positive("controller.l1.k", l1.k)
    _positive("controller.l1.adaptation_period", l1.adaptation_period)
    if l1.filter not in FILTERS:
        raise ScenarioError("controller.l1.filter", l1.filter, f"must be one of {FILTERS}")
    if l1.filter_bandwidth is not None:
        _positive("controller.l1.filter_bandwidth", l1.filter_bandwidth)
        if l1.filter_bandwidth > MAX_FILTER_BANDWIDTH:
            raise ScenarioError("controller.l1.filter_bandwidth", l1.filter_bandwidth,
                                f"must be at most {MAX_FILTER_BANDWIDTH:g} rad/s")
    if len(l1.omega_range) != 2 or not 0.0 < l1.omega_range[0] <= l1.omega_range[1] \
            or l1.omega_range[1] > MAX_OMEGA:
        raise ScenarioError("controller.l1.omega_range", l1.omega_range,
                            f"must be [low, high] with 0 < low <= high <= {MAX_OMEGA:g}")
    _non_negative("disturbance.amplitude", s.disturbance.amplitude)
    _non_negative("disturbance.frequency", s.disturbance.frequency)
    _non_negative("noise.position_std", s.noise.position_std)
    _non_negative("noise.velocity_std", s.noise.velocity_std)
    _non_negative("disturbance.step_time", s.disturbance.step_time)
    _non_negative("disturbance.pulse_time", s.disturbance.pulse_time)
    _non_negative("disturbance.pulse_duration", s.disturbance.pulse_duration)
    f = s.faults
    for name in ("sensor_delay_steps", "actuator_delay_steps"):
        if not 0 <= getattr(f, name) <= steps:
            raise ScenarioError(f"faults.{name}", getattr(f, name),
                                f"must lie in [0, {int(steps)}] (the run's control steps)")
    if not 0.0 <= f.dropout_probability < 1.0:
        raise ScenarioError("faults.dropout_probability", f.dropout_probability,
                            "must lie in [0, 1)")
    for name in ("model_mass_error", "model_gravity_error"):
        if not getattr(ctl, name) > -1.0:
            raise ScenarioError(f"controller.{name}", getattr(ctl, name), "must exceed -1")
    if not 0.0 <= c.t_start <= c.t_end:
        raise ScenarioError("command.t_end", c.t_end,
                            f"must satisfy 0 <= t_start ({c.t_start}) <= t_end")
    if s.robot.kind == "planar_arm":
        if len(c.delta) != 2:
            raise ScenarioError("command.delta", c.delta, "must be [dx, dz] in m")
        _check_reach(s)


AXES = ("x", "y", "z")


def _validate_robot_table(r: RobotConfig) -> None:
    if r.kind not in ROBOT_KINDS:
        raise ScenarioError("robot.kind", r.kind, f"must be one of {ROBOT_KINDS}")
    urdf_keys = [f.name for f in dataclasses.fields(r) if f.name != "kind"]
    if r.kind == "planar_arm":
        given = [k for k in urdf_keys if getattr(r, k) is not None]
        if given:
            raise ScenarioError(f"robot.{given[0]}", getattr(r, given[0]),
                                "applies to kind = 'urdf' only")
        return
    from robots.library import PRESETS

    if r.preset is not None and r.preset not in PRESETS:
        raise ScenarioError("robot.preset", r.preset, f"must be one of {tuple(PRESETS)}")
    if r.preset is None and (r.urdf is None or r.tool_frame is None):
        raise ScenarioError("robot.urdf", r.urdf, "kind = 'urdf' needs robot.preset, or "
                            "robot.urdf and robot.tool_frame")
    if r.task_axes is not None:
        if not r.task_axes or len(set(r.task_axes)) != len(r.task_axes) or any(
                a not in AXES for a in r.task_axes):
            raise ScenarioError("robot.task_axes", r.task_axes,
                                "must be distinct names among 'x', 'y', 'z'")
    if r.tool_offset is not None and len(r.tool_offset) != 3:
        raise ScenarioError("robot.tool_offset", r.tool_offset, "must be [x, y, z] in m")
    for i, x in enumerate(r.tool_offset or ()):
        if abs(x) > MAX_TOOL_OFFSET_M:
            raise ScenarioError(f"robot.tool_offset[{i}]", x,
                                f"must satisfy |offset| <= {MAX_TOOL_OFFSET_M:g} m")
    if r.start_trunk is not None:
        if len(r.start_trunk) != 6:
            raise ScenarioError("robot.start_trunk", r.start_trunk,
                                "must be [x, y, z, roll, pitch, yaw] in m and rad")
        for i, x in enumerate(r.start_trunk):
            if not math.isfinite(x) or abs(x) > MAX_START_TRUNK:
                raise ScenarioError(f"robot.start_trunk[{i}]", x, "must be finite, with "
                                    f"|entry| <= {MAX_START_TRUNK:g} (m, rad)")
    if isinstance(r.stance_height, str) and r.stance_height != "strongest":
        raise ScenarioError("robot.stance_height", r.stance_height,
                            "must be a height in m or 'strongest'")
    if isinstance(r.stance_height, float) and not 0.0 < r.stance_height <= MAX_STANCE_HEIGHT_M:
        raise ScenarioError("robot.stance_height", r.stance_height,
                            f"must lie in (0, {MAX_STANCE_HEIGHT_M:g}] m")
    if r.sole is not None:
        if len(r.sole) != 2:
            raise ScenarioError("robot.sole", r.sole, "must be [length, width] in m (along "
                                "the contact frame's x and y axes)")
        for i, x in enumerate(r.sole):
            if not 0.0 < x <= MAX_SOLE_M:
                raise ScenarioError(f"robot.sole[{i}]", x,
                                    f"must lie in (0, {MAX_SOLE_M:g}] m")
    for name, x in (r.start_joints or {}).items():
        if not math.isfinite(x):
            raise ScenarioError(f"robot.start_joints.{name}", x, "must be finite")
    for key in ("contact_frames", "locked_joints"):
        names = getattr(r, key) or []
        for i, name in enumerate(names):
            if name in names[:i]:
                raise ScenarioError(f"robot.{key}[{i}]", name, "is listed twice")


def split_controller_spec(spec: str) -> tuple[str, str | None]:
    """``"l1pd@qp_force"`` -> (``"l1pd"``, ``"qp_force"``); no ``@`` -> (spec, None)."""
    name, sep, allocator = spec.partition("@")
    return name, (allocator if sep else None)


def check_controller_spec(key: str, spec: str) -> None:
    """Reject a run spec whose controller name is unknown or whose allocator is empty."""
    name, allocator = split_controller_spec(spec)
    if name not in CONTROLLERS:
        raise ScenarioError(key, spec, f"controller must be one of {CONTROLLERS} "
                            "(optionally NAME@ALLOCATOR)" + close_matches(name, CONTROLLERS))
    if allocator is not None and not allocator:
        raise ScenarioError(key, spec, "names no allocator after '@'")


def _check_reach(s: Scenario) -> None:
    """The start and the command path must stay reachable and away from theta = 90 deg."""
    theta0 = s.initial.theta_deg
    if abs(theta0) >= MAX_ARM_ANGLE_DEG:
        raise ScenarioError("initial.theta_deg", theta0, f"must satisfy |theta| < "
                            f"{MAX_ARM_ANGLE_DEG} deg (the arm is singular when vertical)")
    length = s.plant.arm_length
    z_start = length * math.sin(math.radians(theta0))
    z_end = z_start + s.command.delta[1]
    # The command is linear in z, so its extremes are the end points.
    limit = length * math.sin(math.radians(MAX_ARM_ANGLE_DEG))
    if abs(z_end) >= length:
        raise ScenarioError("command.delta", s.command.delta,
                            f"ends at z = {z_end:.4f} m, out of the arm's reach |z| < {length} m")
    if abs(z_end) > limit:
        angle = math.degrees(math.asin(z_end / length))
        raise ScenarioError("command.delta", s.command.delta,
                            f"ends at z = {z_end:.4f} m (theta = {angle:.1f} deg), within "
                            f"{90 - MAX_ARM_ANGLE_DEG:.0f} deg of the arm's vertical singularity")

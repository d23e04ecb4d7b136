"""From a :class:`~scenarios.config.Scenario` to the objects a run needs.

One place turns configuration into the command, the push, the L1 design, the task-space
controllers and the allocator (the robots come from :mod:`scenarios.models`), so the
runner, the design checks and the sweeps agree. :func:`load_scenario` is the public entry
point: it reads a file (or a built-in name), applies overrides and runs every check that
needs the robot model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from l1.design import L1Design, cartesian_design
from l1.errors import L1DesignError
from l1.filters import integrator_filter, second_order_filter
from robots.errors import ConfigError
from robots.planar_arm import configuration, planar_arm
from robots.robot import Robot
from robots.urdf import pose_key
from scenarios.config import Scenario
from scenarios.files import read_scenario
from scenarios.models import (
    controller_robot,
    initial_configuration,
    limit_tuple,
    plant_params,
    plant_robot,
    robot_spec,
    task_dim,
    urdf_effort_limit,
)
from scenarios.output import safe_stem
from scenarios.reach import check_reach
from scenarios.schema import ScenarioError
from scenarios.validation import split_controller_spec, value_at
from wbc.allocation import Allocator
from wbc.errors import AllocatorSpecError
from wbc.registry import make_allocator
from wbc.task_space import (
    CartesianPD,
    L1Cartesian,
    Reference,
    TaskSpaceController,
    per_axis_pd,
)

if TYPE_CHECKING:
    from wbc.legged.trunk_loop import TrunkL1

DRIVE_OF = {"l1": "kg", "l1pd": "pd", "l1pd_ff": "pd+kg"}
"""Drive term of each L1 controller name (``pd`` has no L1 part)."""
PAPER_KP, PAPER_KD = 1000.0, 100.0
"""The paper's per-axis Cartesian PD gains [N/m, N s/m] (the default of every axis)."""


def load_scenario(name_or_file: str, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Read, override, type-check and validate a scenario, its robot included."""
    s = read_scenario(name_or_file, overrides)
    check_robot(s)
    return s


def kpd(s: Scenario, task_dim: int) -> np.ndarray:
    """K_PD (k, 2k): the file's matrix, or the paper's [1000, 100] on every axis."""
    if s.controller.kpd is not None:
        return np.asarray(s.controller.kpd, float)
    return per_axis_pd(PAPER_KP, PAPER_KD, axes=task_dim)


# --- command and disturbances ----------------------------------------------------------


@dataclass(frozen=True)
class RampCommand:
    """Hold ``start``, ramp linearly by ``delta`` over [t_start, t_end], then hold [m, s]."""

    start: np.ndarray
    delta: np.ndarray
    t_start: float
    t_end: float

    def __call__(self, t: float) -> Reference:
        """Commanded position and velocity at time ``t`` (:meth:`trajectory` at one time,
        in scalars: this runs every control tick)."""
        t = float(t)
        span = self.t_end - self.t_start
        if t < self.t_start:
            return Reference(self.start.copy(), np.zeros_like(self.delta))
        if span > 0.0 and t < self.t_end:
            return Reference(self.start + ((t - self.t_start) / span) * self.delta,
                             self.delta / span)
        return Reference(self.start + self.delta, np.zeros_like(self.delta))

    def trajectory(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Commanded positions and velocities at ``times`` [s], shapes (len(times), k)."""
        times = np.asarray(times, float)
        span = self.t_end - self.t_start
        ramping = (times >= self.t_start) & (times < self.t_end) & (span > 0.0)
        done = np.where(times < self.t_start, 0.0, 1.0)
        if span > 0.0:
            done = np.where(ramping, (times - self.t_start) / span, done)
        position = self.start + done[:, None] * self.delta
        rate = self.delta / span if span > 0.0 else np.zeros_like(self.delta)
        velocity = np.where(ramping[:, None], rate, 0.0)
        return position, velocity


def command(s: Scenario, start: np.ndarray) -> RampCommand:
    """The scenario's command, starting at the initial tool position ``start``."""
    c = s.command
    return RampCommand(np.asarray(start, float), np.asarray(c.delta, float), c.t_start, c.t_end)


def push(s: Scenario) -> Callable[[float], np.ndarray] | None:
    """World-frame force on the base [N] as a function of time, or None."""
    d = s.disturbance
    amp, omega = d.amplitude, 2.0 * math.pi * d.frequency
    step, t_step = d.step_amplitude, d.step_time
    if amp == 0.0 and step == 0.0:
        return None
    direction = np.asarray(d.direction, float) / np.linalg.norm(d.direction)

    def force(t: float) -> np.ndarray:
        f = amp * math.sin(omega * t) + (step if t >= t_step else 0.0)
        return f * direction

    return force


# --- controllers and allocators --------------------------------------------------------


def filter_bandwidth(s: Scenario) -> float:
    """w_f of the second-order filter [rad/s]: the file's value, or 2 k (Butterworth C(s))."""
    cfg = s.controller.l1
    return cfg.filter_bandwidth if cfg.filter_bandwidth is not None else 2.0 * cfg.k


def l1_design(s: Scenario) -> L1Design:
    """The L1 design of the scenario: the paper's structure on every task axis (built once
    per distinct set of design numbers; designs are immutable)."""
    cfg = s.controller.l1
    bandwidth = filter_bandwidth(s) if cfg.filter != "integrator" else None
    try:
        return _l1_design(s.controller.expected_mass, task_dim(s),
                          tuple(map(tuple, cfg.a_m_block)), cfg.k, cfg.filter, bandwidth,
                          cfg.adaptation_period, s.controller.control_period, cfg.eta2m)
    except L1DesignError as exc:  # name the key the user set, not the internal matrix
        key = _DESIGN_KEYS.get(exc.key)
        if key is None:
            raise
        raise ScenarioError(key, value_at(s, key), exc.reason.replace(
            "all eigenvalues", "every eigenvalue of A_m = blockdiag(a_m_block, ...)")) from None


@lru_cache(maxsize=64)
def _l1_design(expected_mass: float, axes: int, a_m_block: tuple, k: float, filter_kind: str,
               bandwidth: float | None, adaptation_period: float, control_period: float,
               eta2m: bool) -> L1Design:
    d = integrator_filter() if filter_kind == "integrator" else second_order_filter(bandwidth)
    return cartesian_design(expected_mass, axes=axes, a_m_block=np.asarray(a_m_block, float),
                            k=k, d=d, adaptation_period=adaptation_period,
                            control_period=control_period, use_eta2m=eta2m)


_DESIGN_KEYS = {"a_m": "controller.l1.a_m_block", "expected_mass": "controller.expected_mass",
                "adaptation_period": "controller.l1.adaptation_period",
                "control_period": "controller.control_period"}
_TRUNK_DESIGN_KEYS = {"a_m": "controller.trunk.a_m_block", "k": "controller.trunk.k",
                      "expected_mass": "controller.model_mass_error",
                      "adaptation_period": "controller.trunk.adaptation_period",
                      "control_period": "controller.control_period"}


def task_controller(name: str, s: Scenario, design: L1Design | None = None
                    ) -> TaskSpaceController:
    """The task-space controller called ``name`` (pd, l1, l1pd, l1pd_ff)."""
    k_pd = kpd(s, task_dim(s))
    if name == "pd":
        return CartesianPD(k_pd)
    return L1Cartesian(design or l1_design(s), k_pd, DRIVE_OF[name])


def allocator(s: Scenario, name: str | None = None, controller: str = "pd") -> Allocator:
    """The allocation step ``name`` (default: ``controller.allocator``), limited to the
    actuators' limits (``plant.effort_limit``, or the URDF's), for task controller
    ``controller`` (an L1 controller also runs the trunk's L1 loop in ``qp_wbc`` when
    ``controller.trunk.adaptive``)."""
    name = name or s.controller.allocator
    if s.robot.kind == "planar_arm":
        limit = None if s.plant.effort_limit is None else np.asarray(s.plant.effort_limit, float)
    else:
        limit = controller_robot(s).effort_limit
    options = {}
    if name == "qp_wbc":
        options = {"gains": s.controller.wbc, "trunk": s.trunk, "gait": s.gait,
                   "control_period": s.controller.control_period,
                   "trunk_loop": s.controller.trunk if controller in DRIVE_OF else None}
    return make_allocator(name, limit, s.controller.qp_solver, **options)


# --- checks that need the robot ---------------------------------------------------------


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
    if s.controller.trunk.adaptive:
        trunk_loop(s, controller_robot(s), q0)  # the model the QP runs it on
    if s.gait.walking and not robot.contact_frames:
        raise ScenarioError("gait.kind", s.gait.kind, f"needs a legged robot: {robot.name!r} "
                            "has no contact frames")
    if s.gait.walking and len(robot.contact_frames) != 4:
        raise ScenarioError("robot.contact_frames", list(robot.contact_frames),
                            f"a {s.gait.kind} steps 4 feet (FL, FR, RL, RR order), not "
                            f"{len(robot.contact_frames)}")
    check_allocators(s, robot, s.controllers)  # the file's own list (a run's: check_runnable)
    if s.robot.kind == "planar_arm":
        check_effort_limits(s)
    else:
        # a walking trunk carries the tool: what the arm must reach is the command's end
        # relative to where the trunk reference has moved by then
        walked = s.gait.speed * max(s.command.t_end - s.gait.start_time, 0.0) \
            if s.gait.walking and robot.floating_base else 0.0
        delta = np.asarray(s.command.delta, float)
        check_reach(robot, q0, delta - _along_x(robot, walked), reported=delta,
                    pose=pose_key(robot_spec(s)))
    return robot


def _along_x(robot: Robot, distance: float) -> np.ndarray:
    """A task vector (k entries, one per task axis) with ``distance`` [m] on the world x
    axis and zero on the others (all zero when x is not a task axis)."""
    offset = np.zeros(robot.task_dim)
    if 0 in robot.task_axes:
        offset[list(robot.task_axes).index(0)] = distance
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


def _spec_key(key: str, i: int) -> str:
    """Where the i-th controller spec came from, for messages: ``controllers[i]`` in a
    scenario or sweep file, the flag itself (``--controller``) on the command line."""
    return f"{key}[{i}]" if key == "controllers" else key


def check_unique(controllers: list[str] | tuple[str, ...], key: str = "controllers") -> None:
    """Every controller of a run must be named once, and their log files
    (:func:`~scenarios.output.safe_stem`) must differ: two plug-ins of the same class in
    files of the same name in two folders would write one file over the other."""
    stems: dict[str, str] = {}
    for i, spec in enumerate(controllers):
        where = _spec_key(key, i)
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
        where = _spec_key(key, i) if own else "controller.allocator"
        if robot.floating_base and alloc in FIXED_BASE_ALLOCATORS:
            raise ScenarioError(where, spec if own else alloc,
                                f"cannot balance the floating-base robot {robot.name!r} on "
                                "its feet; use 'qp_wbc' (the whole-body QP with contacts)")
        if s.gait.walking and alloc != "qp_wbc":
            raise ScenarioError(where, spec if own else alloc,
                                "must use 'qp_wbc' for a walking gait (it owns the contact "
                                "switching)")


def check_runnable(s: Scenario, controllers: list[str] | tuple[str, ...],
                   built: set[tuple] | None = None, key: str = "controllers") -> None:
    """Everything a run of ``controllers`` on ``s`` would only find out once running:
    the robot checks, the L1 design, and every controller's allocator and QP solver.

    Called before the first run (``l1wbc run``, every sweep case). ``built`` holds the
    (allocator, effort limit, solver) triples already constructed: they are all that
    :func:`allocator` depends on, so across sweep cases each is built once. ``key`` names
    where the controller specs came from in messages (``"--controller"`` on the CLI).
    """
    built = set() if built is None else built
    robot = check_robot(s)
    check_unique(controllers, key)
    check_allocators(s, robot, controllers, key)
    names = [split_controller_spec(spec) for spec in controllers]
    if any(name != "pd" for name, _ in names):  # every other controller is an L1 design
        l1_design(s)
    limit = limit_tuple(s)
    for i, (spec, (_, spec_allocator)) in enumerate(zip(controllers, names, strict=True)):
        triple = (spec_allocator or s.controller.allocator, limit, s.controller.qp_solver,
                  repr(s.robot))
        if triple in built:
            continue
        try:
            allocator(s, spec_allocator)
        except AllocatorSpecError as exc:
            if spec_allocator is None:  # the scenario's controller.allocator: key says so
                raise
            raise ScenarioError(_spec_key(key, i), spec,
                                f"{exc.field} = {exc.value!r}: {exc.reason}") from None
        built.add(triple)

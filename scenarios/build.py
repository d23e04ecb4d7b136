"""From a :class:`~scenarios.config.Scenario` to the objects a run needs.

One place turns configuration into the command, the push, the L1 design, the task-space
controllers and the allocator (the robots come from :mod:`scenarios.models`), so the
runner, the design checks and the sweeps agree. :func:`load_scenario` is the public entry
point: it reads a file (or a built-in name), applies overrides and runs every check that
needs the robot model (:mod:`scenarios.preflight`); :func:`check_runnable` builds a run's
L1 designs and allocators once, before the run, to find what only they would find.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from l1.design import L1Design, cartesian_design
from l1.errors import L1DesignError
from l1.filters import integrator_filter, second_order_filter
from robots.terrain import Ground, make_ground
from scenarios.config import Scenario
from scenarios.files import read_scenario
from scenarios.models import (
    controller_robot,
    l1_design_mass,
    limit_tuple,
    task_dim,
)
from scenarios.preflight import check_allocators, check_robot, check_unique, spec_key
from scenarios.schema import ScenarioError
from scenarios.tool_command import PathCommand
from scenarios.validation import split_controller_spec, value_at
from wbc.allocation import Allocator
from wbc.errors import AllocatorSpecError
from wbc.legged.trunk import trunk_pose
from wbc.legged.velocity import PlacedPath
from wbc.registry import make_allocator
from wbc.task_space import (
    CartesianPD,
    L1Cartesian,
    Reference,
    TaskSpaceController,
    per_axis_pd,
)

if TYPE_CHECKING:
    pass

DRIVE_OF = {"l1": "kg", "l1pd": "pd", "l1pd_ff": "pd+kg"}
"""Drive term of each L1 controller name (``pd`` has no L1 part)."""
PAPER_KP, PAPER_KD = 1000.0, 100.0
"""The paper's per-axis Cartesian PD gains [N/m, N s/m] (the default of every axis)."""
PAPER_MASS = 5.0
"""The paper's expected object mass [kg], the mass its gains move (14 rad/s, 0.71)."""


def load_scenario(name_or_file: str, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Read, override, type-check and validate a scenario, its robot included
    (:func:`scenarios.preflight.check_robot`)."""
    s = read_scenario(name_or_file, overrides)
    check_robot(s)
    return s


def kpd(s: Scenario, task_dim: int) -> np.ndarray:
    """K_PD (k, 2k): the file's matrix, or the paper's [1000, 100] on every axis; with the
    tool on a trunk (a robot without an arm), the paper's gains per kilogram of the mass
    they move, ``[1000, 100] / 5 kg * m_hat`` (the same 14 rad/s and damping ratio 0.71 on
    the whole robot's mass that the paper's gains give its 5 kg object)."""
    if s.controller.kpd is not None:
        return np.asarray(s.controller.kpd, float)
    if s.robot.kind == "urdf" and controller_robot(s).tool_on_trunk:
        return per_axis_pd(PAPER_KP / PAPER_MASS, PAPER_KD / PAPER_MASS,
                           scale=l1_design_mass(s), axes=task_dim)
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


def command(s: Scenario, start: np.ndarray, q0: np.ndarray | None = None
            ) -> RampCommand | PathCommand:
    """The scenario's command, starting at the initial tool position ``start``; with
    ``command.follow_path``, carried along the trunk path of the gait from the controller
    robot's start configuration ``q0`` (:mod:`scenarios.tool_command`)."""
    c = s.command
    ramp = RampCommand(np.asarray(start, float), np.asarray(c.delta, float), c.t_start,
                       c.t_end)
    if not c.follow_path:
        return ramp
    if q0 is None:
        raise ValueError("a command that follows the trunk's path needs the start q0")
    yaw0 = float(pin.rpy.matrixToRpy(trunk_pose(q0).rotation)[2])  # as the legged layer's
    return PathCommand(ramp, PlacedPath(s.gait.path, float(q0[0]), float(q0[1]), yaw0),
                       ground(s))


def push(s: Scenario) -> Callable[[float], np.ndarray] | None:
    """World-frame force on the base [N] as a function of time, or None."""
    d = s.disturbance
    amp, omega = d.amplitude, 2.0 * math.pi * d.frequency
    step, t_step = d.step_amplitude, d.step_time
    pulse, pulse_start, pulse_end = (d.pulse_amplitude, d.pulse_time,
                                     d.pulse_time + d.pulse_duration)
    if amp == 0.0 and step == 0.0 and (pulse == 0.0 or d.pulse_duration == 0.0):
        return None
    direction = np.asarray(d.direction, float) / np.linalg.norm(d.direction)

    def force(t: float) -> np.ndarray:
        f = amp * math.sin(omega * t) + (step if t >= t_step else 0.0)
        if pulse_start <= t < pulse_end:
            f += pulse
        return f * direction

    return force


def ground(s: Scenario) -> Ground:
    """The ground of ``[terrain]`` (:func:`robots.terrain.make_ground`)."""
    return make_ground(s.terrain)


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
        return _l1_design(l1_design_mass(s), task_dim(s),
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
                   "trunk_loop": s.controller.trunk if controller in DRIVE_OF else None,
                   "ground": ground(s)}
    return make_allocator(name, limit, s.controller.qp_solver, **options)


# --- what a run would only find out once running -------------------------------------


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
            raise ScenarioError(spec_key(key, i), spec,
                                f"{exc.field} = {exc.value!r}: {exc.reason}") from None
        built.add(triple)

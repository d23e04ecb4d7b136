"""From a :class:`~scenarios.config.Scenario` to the objects a run needs.

One place turns configuration into robots, the command, the push, the L1 design, the
task-space controllers and the allocator, so the runner and the design checks agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from l1.design import L1Design, paper_design
from l1.filters import integrator_filter, second_order_filter
from robots.planar_arm import PlanarArmParams, configuration, planar_arm
from robots.robot import Robot
from scenarios.config import Scenario, split_controller_spec
from scenarios.schema import ScenarioError
from wbc.allocation import Allocator
from wbc.registry import AllocatorSpecError, make_allocator
from wbc.task_space import CartesianPD, L1Cartesian, Reference, TaskSpaceController

DRIVE_OF = {"l1": "kg", "l1pd": "pd", "l1pd_ff": "pd+kg"}
"""Drive term of each L1 controller name (``pd`` has no L1 part)."""


def plant_params(s: Scenario) -> PlanarArmParams:
    """The true robot's parameters."""
    p = s.plant
    return PlanarArmParams(base_mass=p.base_mass, arm_mass=p.arm_mass, arm_length=p.arm_length,
                           arm_com_ratio=p.arm_com_ratio, object_mass=p.object_mass,
                           gravity=p.gravity)


def controller_params(s: Scenario) -> PlanarArmParams:
    """The controllers' model: the plant's kinematics with the expected object mass and
    the configured base/arm mass and gravity errors."""
    p, c = plant_params(s), s.controller
    scale = 1.0 + c.model_mass_error
    return PlanarArmParams(base_mass=p.base_mass * scale, arm_mass=p.arm_mass * scale,
                           arm_length=p.arm_length, arm_com_ratio=p.arm_com_ratio,
                           object_mass=c.expected_mass,
                           gravity=p.gravity * (1.0 + c.model_gravity_error))


def plant_robot(s: Scenario) -> Robot:
    """The true robot (Pinocchio model with the true object mass)."""
    return planar_arm(plant_params(s))


def controller_robot(s: Scenario) -> Robot:
    """The controllers' own robot model (its own pin.Data)."""
    return planar_arm(controller_params(s))


def initial_configuration(s: Scenario) -> np.ndarray:
    """q0 = [x_b, theta] [m, rad]."""
    return configuration(s.initial.base_x, math.radians(s.initial.theta_deg))


@dataclass(frozen=True)
class RampCommand:
    """Hold ``start``, ramp linearly by ``delta`` over [t_start, t_end], then hold [m, s]."""

    start: np.ndarray
    delta: np.ndarray
    t_start: float
    t_end: float

    def __call__(self, t: float) -> Reference:
        """Commanded position and velocity at time ``t``."""
        span = self.t_end - self.t_start
        if t < self.t_start or span <= 0.0:
            done = 0.0 if t < self.t_start else 1.0
            return Reference(self.start + done * self.delta, np.zeros_like(self.delta))
        if t >= self.t_end:
            return Reference(self.start + self.delta, np.zeros_like(self.delta))
        return Reference(self.start + (t - self.t_start) / span * self.delta, self.delta / span)


def command(s: Scenario, start: np.ndarray) -> RampCommand:
    """The scenario's command, starting at the initial EE position ``start``."""
    c = s.command
    return RampCommand(np.asarray(start, float), np.asarray(c.delta, float), c.t_start, c.t_end)


def push(s: Scenario):
    """World-frame force on the base [N] as a function of time, or None."""
    d = s.disturbance
    amp, omega = d.amplitude, 2.0 * math.pi * d.frequency
    step, t_step = d.step_amplitude, d.step_time
    if amp == 0.0 and step == 0.0:
        return None

    def force(t: float) -> np.ndarray:
        f = amp * math.sin(omega * t) + (step if t >= t_step else 0.0)
        return np.array([f, 0.0, 0.0])

    return force


def filter_bandwidth(s: Scenario) -> float:
    """w_f of the second-order filter [rad/s]: the file's value, or 2 k (Butterworth C(s))."""
    cfg = s.controller.l1
    return cfg.filter_bandwidth if cfg.filter_bandwidth is not None else 2.0 * cfg.k


def l1_design(s: Scenario) -> L1Design:
    """The L1 design of the scenario (paper structure, gains from the file)."""
    cfg = s.controller.l1
    if cfg.filter == "integrator":
        d = integrator_filter()
    else:
        d = second_order_filter(filter_bandwidth(s))
    block = np.asarray(cfg.a_m_block, float)
    return paper_design(
        s.controller.expected_mass, a_m=np.kron(np.eye(2), block), k=cfg.k * np.eye(2), d=d,
        adaptation_period=cfg.adaptation_period, control_period=s.controller.control_period,
        use_eta2m=cfg.eta2m)


def task_controller(name: str, s: Scenario, design: L1Design | None = None
                    ) -> TaskSpaceController:
    """The task-space controller called ``name`` (pd, l1, l1pd, l1pd_ff)."""
    k_pd = np.asarray(s.controller.kpd, float)
    if name == "pd":
        return CartesianPD(k_pd)
    return L1Cartesian(design or l1_design(s), k_pd, DRIVE_OF[name])


def check_effort_limits(s: Scenario) -> None:
    """Reject ``plant.effort_limit`` below the true gravity load of a hold.

    The holds at the start and at the end of the command must be feasible: the limit
    must exceed |g(q)| of the TRUE plant (its object mass) at both configurations.
    """
    if s.plant.effort_limit is None:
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


def allocator(s: Scenario, name: str | None = None) -> Allocator:
    """The allocation step ``name`` (default: ``controller.allocator``), limited to
    ``plant.effort_limit``."""
    limit = None if s.plant.effort_limit is None else np.asarray(s.plant.effort_limit, float)
    return make_allocator(name or s.controller.allocator, limit, s.controller.qp_solver)


def check_runnable(s: Scenario, controllers: list[str] | tuple[str, ...],
                   built: set[tuple] | None = None) -> None:
    """Everything a run of ``controllers`` on ``s`` would only find out once running:
    effort limits, the L1 design, and every controller's allocator and QP solver.

    Called before the first run (``l1wbc run``, every sweep case). ``built`` holds the
    (allocator, effort limit, solver) triples already constructed: they are all that
    :func:`allocator` depends on, so across sweep cases each is built once.
    """
    built = set() if built is None else built
    check_effort_limits(s)
    names = [split_controller_spec(spec) for spec in controllers]
    if any(name != "pd" for name, _ in names):  # every other controller is an L1 design
        l1_design(s)
    limit = None if s.plant.effort_limit is None else tuple(s.plant.effort_limit)
    for i, (spec, (_, spec_allocator)) in enumerate(zip(controllers, names, strict=True)):
        triple = (spec_allocator or s.controller.allocator, limit, s.controller.qp_solver)
        if triple in built:
            continue
        try:
            allocator(s, spec_allocator)
        except AllocatorSpecError as exc:
            if spec_allocator is None:  # the scenario's controller.allocator: key says so
                raise
            raise ScenarioError(f"controllers[{i}]", spec, f"{exc.field} = {exc.value!r}: "
                                f"{exc.reason}") from None
        built.add(triple)

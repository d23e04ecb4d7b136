"""Design checks of a scenario's controllers, before any simulation.

The static L1 checks (Hurwitz, controllability, filter loop over the omega range,
K_g, eq. (26)) depend only on the design; the closed-loop eigenvalues and the input
delay margin are computed for the scenario's TRUE plant (its object mass), linearized
at the initial configuration, in closed loop with the sampled controller exactly as it
runs (see :mod:`l1.closed_loop`).

On the paper's robot the closed-loop checks are the closed form of :mod:`l1.closed_loop`
(the plant under tau = J^T F, the L1 law written out). On a fixed-base robot from URDF
they are the run's own loop (plant, controller and the allocator or whole-body QP that
runs), linearized numerically about its hold (:mod:`scenarios.sampled_loop`); a standing
legged robot's the same way, on the contact plant with its feet held, restricted to the
states that keep them where they stand. A walking robot's loop is periodic (a gait
cycle), not a hold: not applicable, with the reason (never a number that means something
else).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from l1.checks import CheckResult, DesignReport, design_report
from robots.errors import ConfigError
from robots.linearize import linearize
from scenarios import build, models, preflight
from scenarios.config import Scenario
from scenarios.validation import split_controller_spec


def controller_reports(s: Scenario, controllers: list[str] | None = None,
                       delay: bool = True, legged_loop: bool = False
                       ) -> dict[str, DesignReport]:
    """One :class:`DesignReport` per controller of ``s`` (``delay`` False leaves out the
    numerical delay margin of a URDF robot, the costliest check, and a standing legged
    robot's loop unless ``legged_loop``: seconds per controller, which ``l1wbc run``
    spends on its refusal check anyway and a batch of built-in runs does not)."""
    planar = s.robot.kind == "planar_arm"
    plant = linearize(models.plant_robot(s), models.initial_configuration(s)) if planar else None
    k_pd = build.kpd(s, models.task_dim(s))
    design = build.l1_design(s)
    floating = not planar and models.controller_robot(s).floating_base
    skipped = {}
    if floating and s.gait.walking:
        skipped = {name: WALKING for name in ("closed_loop_eigenvalues", "delay_margin")}
    elif floating and not delay and not legged_loop:
        skipped = {name: ("computed by l1wbc check (a legged robot's loop takes seconds to "
                          "linearize)") for name in ("closed_loop_eigenvalues", "delay_margin")}
    elif not planar and not delay:
        skipped = {"delay_margin": "computed by l1wbc check (it runs the loop at several "
                                   "delays)"}
    numeric = not planar and "closed_loop_eigenvalues" not in skipped
    by_name: dict[str, DesignReport] = {}
    out = {}
    for spec in controllers or s.controllers:
        name = split_controller_spec(spec)[0]
        if name not in by_name:
            try:
                by_name[name] = _report(name, s, design, k_pd, plant)
                if numeric:
                    found, reasons = sampled_loop_checks(s, spec, delay)
                    by_name[name].checks.extend(found)
                    by_name[name].not_applicable.update(reasons)
            except ConfigError:
                raise
            except (np.linalg.LinAlgError, ArithmeticError, ValueError) as exc:
                by_name[name] = DesignReport([CheckResult(
                    "design_checks", False, None,
                    f"the checks failed numerically ({type(exc).__name__}: {exc}); the "
                    "gains are likely far outside any stable design")])
            by_name[name].not_applicable.update(skipped)
        out[spec] = by_name[name]
    return out


WALKING = ("a walking robot's loop is periodic (a gait cycle), not a hold: it has no fixed "
           "point to linearize about; run it and read the warnings l1wbc run prints")
"""Why a walking robot has no closed-loop checks."""


def sampled_loop_checks(s: Scenario, controller: str, delay: bool = True
                        ) -> tuple[list[CheckResult], dict[str, str]]:
    """``closed_loop_eigenvalues`` (and with ``delay``, ``delay_margin``) of a URDF robot's
    run loop about its hold (:mod:`scenarios.sampled_loop`), and the checks that do not
    apply, with the reason (an allocator whose ticks need an iterative solve)."""
    from scenarios import sampled_loop

    loop = sampled_loop.cached_loop(s, controller)
    if not sampled_loop.differentiable(loop):
        names = ("closed_loop_eigenvalues", "delay_margin") if delay else \
            ("closed_loop_eigenvalues",)
        return [], {name: sampled_loop.ITERATIVE for name in names}
    out = [CheckResult("closed_loop_eigenvalues", loop.passes,
                       loop.spectral_radius if loop.hold_found else math.nan,
                       sampled_loop.describe(loop))]
    if delay:
        dt, top = s.controller.control_period, 20
        steps = sampled_loop.delay_margin(s, controller, top) if loop.hold_found else -1
        if steps is None:
            out.append(CheckResult("delay_margin", True, top * dt,
                                   f"no instability up to {top * dt * 1e3:g} ms (effort delay)"))
        elif steps < 0:
            out.append(CheckResult("delay_margin", False, 0.0,
                                   "the hold is unstable (or not found) without any delay"))
        else:
            out.append(CheckResult("delay_margin", steps >= 1, steps * dt,
                                   f"stable up to {steps * dt * 1e3:g} ms of effort delay, "
                                   f"unstable at {(steps + 1) * dt * 1e3:g} ms"))
    return out, {}


def _report(name: str, s: Scenario, design, k_pd, plant) -> DesignReport:
    if name == "pd":
        return design_report(None, k_pd, None, plant, tuple(s.controller.l1.omega_range),
                             control_period=s.controller.control_period)
    return design_report(design, k_pd, build.DRIVE_OF[name], plant,
                         tuple(s.controller.l1.omega_range))


def trunk_loop_report(s: Scenario) -> DesignReport | None:
    """The design checks of the trunk's L1 loop (``controller.trunk.adaptive`` on a legged
    robot), with the controller model's composite inertias at the start pose; None when
    the scenario runs no trunk loop. Closed-loop checks do not apply (the QP runs it)."""
    if not s.controller.trunk.adaptive or s.robot.kind == "planar_arm":
        return None
    loop = preflight.trunk_loop(s, models.controller_robot(s), models.initial_configuration(s))
    report = design_report(loop.design, loop.controller.k_pd, "pd", None,
                           tuple(s.controller.l1.omega_range))
    report.not_applicable.update({
        name: "the trunk loop runs inside the whole-body QP, which is not a linear map"
        for name in ("closed_loop_eigenvalues", "delay_margin")})
    return report


def design_report_text(s: Scenario, controllers: list[str] | None = None) -> str:
    """The reports as printable text, one block per controller."""
    where = (f"linearized at theta = {s.initial.theta_deg} deg" if s.robot.kind == "planar_arm"
             else f"robot {models.robot_spec(s).name}")
    header = (f"design checks for {s.name} (plant object mass {s.plant.object_mass} kg, "
              f"controllers assume {s.controller.expected_mass} kg, {where})")
    blocks = [header]
    for name, rep in controller_reports(s, controllers).items():
        blocks.append(f"\n[{name}]\n{rep.format()}")
    trunk = trunk_loop_report(s)
    if trunk is not None:
        blocks.append(f"\n[trunk loop of the L1 controllers (height, roll, pitch)]\n"
                      f"{trunk.format()}")
    legs = load_bound_text(s)
    if legs:
        blocks.append(legs)
    return "\n".join(blocks)


def load_bound_text(s: Scenario) -> str:
    """The heaviest load the legs carry at the start pose, per number of stance feet (a
    floating base with feet only; wbc/legged/load_bound.py), or ""."""
    if s.robot.kind != "urdf":
        return ""
    robot = models.controller_robot(s)
    if not robot.floating_base or not robot.contact_frames:
        return ""
    from robots.standing import stance_at_height
    from wbc.legged.load_bound import load_bound

    q0 = models.initial_configuration(s)
    lines = ["", "[legs: the heaviest load at the start pose, quasi-static, equal shares]"]
    for down in range(len(robot.contact_frames), 1, -1):
        bound = load_bound(robot, q0, down)
        leg = bound.limiting
        lines.append(f"{down} feet down: {bound.load:.1f} kg beyond the model's "
                     f"{bound.robot_mass:.1f} kg ({leg.foot} at most {leg.force:.0f} N, "
                     f"{leg.joint} on its limit {abs(leg.joint_torque):g} N m)")
    lines.append("a gait falls below it (the stance feet also accelerate the trunk): a "
                 "trot has 2 feet down, a crawl 3")
    height = models.strongest_height(replace(models.robot_spec(s), stance_height=None))
    try:
        strong = stance_at_height(robot, q0, height)
    except ConfigError:  # the legs of the controllers' model do not reach it
        return "\n".join(lines)
    bounds = [load_bound(robot, strong, down)
              for down in range(len(robot.contact_frames), 1, -1)]
    leg = bounds[0].limiting
    loads = ", ".join(f"{b.feet_down} feet {b.load:.1f} kg" for b in bounds)
    lines.append(f"strongest stance (robot.stance_height = \"strongest\"): trunk at "
                 f"{height:.3f} m, {leg.foot} at most {leg.force:.0f} N "
                 f"({leg.joint}): {loads}")
    return "\n".join(lines)

"""Design checks of a scenario's controllers, before any simulation.

The static L1 checks (Hurwitz, controllability, filter loop over the omega range,
K_g, eq. (26)) depend only on the design; the closed-loop eigenvalues and the input
delay margin are computed for the scenario's TRUE plant (its object mass), linearized
at the initial configuration, in closed loop with the sampled controller exactly as it
runs (see :mod:`l1.closed_loop`).
"""

from __future__ import annotations

import numpy as np

from l1.checks import DesignReport, design_report
from robots.linearize import linearize
from scenarios import build
from scenarios.config import Scenario, split_controller_spec


def controller_reports(s: Scenario, controllers: list[str] | None = None
                       ) -> dict[str, DesignReport]:
    """One :class:`DesignReport` per controller of ``s``."""
    plant = linearize(build.plant_robot(s), build.initial_configuration(s))
    k_pd = np.asarray(s.controller.kpd, float)
    design = build.l1_design(s)
    by_name: dict[str, DesignReport] = {}
    out = {}
    for spec in controllers or s.controllers:
        name = split_controller_spec(spec)[0]
        if name not in by_name:
            if name == "pd":
                by_name[name] = design_report(None, k_pd, None, plant,
                                              tuple(s.controller.l1.omega_range),
                                              control_period=s.controller.control_period)
            else:
                by_name[name] = design_report(design, k_pd, build.DRIVE_OF[name], plant,
                                              tuple(s.controller.l1.omega_range))
        out[spec] = by_name[name]
    return out


def design_report_text(s: Scenario, controllers: list[str] | None = None) -> str:
    """The reports as printable text, one block per controller."""
    header = (f"design checks for {s.name} (plant object mass {s.plant.object_mass} kg, "
              f"controllers assume {s.controller.expected_mass} kg, linearized at "
              f"theta = {s.initial.theta_deg} deg)")
    blocks = [header]
    for name, rep in controller_reports(s, controllers).items():
        blocks.append(f"\n[{name}]\n{rep.format()}")
    return "\n".join(blocks)

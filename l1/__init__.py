"""L1 adaptive control with piecewise-constant adaptation, and its design checks."""

from l1.controller import L1AdaptiveController, L1Step
from l1.design import L1Design, paper_design
from l1.errors import L1DesignError
from l1.filters import integrator_filter, l1_control_law, second_order_filter

__all__ = [
    "L1AdaptiveController",
    "L1Design",
    "L1DesignError",
    "L1Step",
    "integrator_filter",
    "l1_control_law",
    "paper_design",
    "second_order_filter",
]

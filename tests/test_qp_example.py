"""The worked example: a user-written task and allocator, selected by dotted path."""

from __future__ import annotations

import numpy as np

from robots.planar_arm import planar_arm
from tests.qp_helpers import state
from wbc.allocation import AllocationResult, Allocator
from wbc.registry import make_allocator

PATH = "examples.custom_allocator:SmoothEffortAllocator"
LIMIT = np.array([40.0, 8.0])


def test_dotted_path_loads_and_satisfies_the_protocol() -> None:
    allocator = make_allocator(PATH, LIMIT, "qpsolvers:daqp")
    assert isinstance(allocator, Allocator)
    robot = planar_arm()
    allocator.reset(robot)
    q, v, kin = state(robot, 30.0)
    result = allocator.allocate(np.array([5.0, 30.0]), kin)
    assert isinstance(result, AllocationResult) and not result.info["fallback"]
    np.testing.assert_allclose(result.tau, kin.task.jacobian.T @ [5.0, 30.0], atol=1e-5)


def test_the_rate_task_filters_a_step() -> None:
    """Unconstrained, square J: a first-order lag per tick (see the module docstring):
    the step response starts well short of J^T F, decreases monotonically, converges."""
    allocator = make_allocator(PATH, None, "proxsuite")
    robot = planar_arm()
    allocator.reset(robot)
    q, v, kin = state(robot, 30.0)
    allocator.allocate(np.zeros(2), kin)
    target = kin.task.jacobian.T @ np.array([0.0, 50.0])
    gaps = []
    for _ in range(200):
        result = allocator.allocate(np.array([0.0, 50.0]), kin)
        gaps.append(np.linalg.norm(result.tau - target))
    assert all(b < a for a, b in zip(gaps, gaps[1:], strict=False) if a > 1e-4)
    assert gaps[0] > 0.3 * np.linalg.norm(target) and gaps[-1] < 1e-3


def test_runs_from_a_scenario_file(tmp_path) -> None:
    from scenarios.build import load_scenario
    from scenarios.files import read_raw
    from scenarios.runner import simulate

    _, source = read_raw("paper-fig4")
    text = open(source).read().replace(
        "[controller]", f'[controller]\nallocator = "{PATH}"\nqp_solver = "proxsuite"', 1)
    path = tmp_path / "custom.toml"
    path.write_text(text)
    scenario = load_scenario(str(path), ["duration=0.3"])
    assert scenario.controller.allocator == PATH
    log = simulate(scenario, "l1pd")
    assert log.status == "ok" and len(log.qp_info) == 300
    assert not any(info["fallback"] for info in log.qp_info)

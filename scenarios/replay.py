"""Replaying a closed-loop run's states through a fresh controller and allocator.

A replay feeds the measured states of one :func:`scenarios.runner.simulate` run, tick by
tick, to a new task controller and allocator of the same scenario, so that their warm
starts, active sets and stance switches are those of the run, while nothing integrates:
what the benchmarks time (``benchmarks/bench_wbc.py``), export (``benchmarks/placo``) and
the tests record, one tick at a time.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from robots.kinematics import Kinematics
from robots.robot import Robot
from scenarios import build, models
from scenarios.config import Scenario
from scenarios.log import RunLog
from scenarios.runner import simulate
from wbc.allocation import AllocationResult


@dataclass
class Replay:
    """One run of ``controller`` on a scenario and the fresh pair its states go through.

    Attributes:
        log: the run that was simulated. robot: the controllers' model.
        controller: the task controller, reset to the run's first state.
        allocator: the allocator, reset for ``robot``.
        reference: the command trajectory (time [s] -> the controller's reference).
    """

    log: RunLog
    robot: Robot
    controller: Any
    allocator: Any
    reference: Any

    def ticks(self, start: int = 0, stop: int | None = None
              ) -> Iterator[tuple[int, Kinematics, AllocationResult]]:
        """(k, kinematics, allocation) for the run's ticks ``start`` to ``stop`` (its end):
        the state of tick k through the controller and the allocator, the realized force
        told back to the controller."""
        log = self.log
        for k in range(start, len(log.t) if stop is None else stop):
            kin = self.robot.kinematics(log.q[k], log.v[k], log.t[k])
            command = self.controller.command(kin.task.state, self.reference(log.t[k]))
            result = self.allocator.allocate(command.force, kin)
            self.controller.observe_applied(result.applied_force)
            after_tick = getattr(self.allocator, "after_tick", None)
            if after_tick is not None:
                after_tick()
            yield k, kin, result


def replay(s: Scenario, controller: str = "l1pd") -> Replay:
    """Simulate ``controller`` (a controller name, without ``@ALLOCATOR``: the scenario's
    allocator) on ``s`` and build the fresh controller and allocator its states go
    through."""
    log = simulate(s, controller)
    robot = models.controller_robot(s)
    task_controller = build.task_controller(controller, s)
    allocator = build.allocator(s, controller=controller)
    allocator.reset(robot)
    reference = build.command(s, robot.kinematics(log.q[0], log.v[0]).task.position,
                              log.q[0])
    task_controller.reset(log.X[0])
    return Replay(log, robot, task_controller, allocator, reference)

"""paper-limits: effort limits bind during a fast lift; no allocator exceeds them and the
L1 variants recover (no wind-up) because the predictor is fed the applied force."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from scenarios import build
from scenarios.build import load_scenario
from scenarios.metrics import compute_metrics
from scenarios.runner import simulate
from scenarios.schema import ScenarioError
from wbc.task_space import L1Cartesian

SPECS = ("pd", "l1pd", "l1pd@qp_force", "l1pd@qp_dynamics")


@functools.cache
def run(spec: str):
    log = simulate(load_scenario("paper-limits"), spec)
    return log, compute_metrics(log)


@pytest.mark.parametrize("spec", SPECS)
def test_efforts_never_exceed_the_limits(spec):
    log, m = run(spec)
    limit = np.array(log.scenario["plant"]["effort_limit"])
    assert np.all(np.abs(log.tau) <= limit + 1e-9)
    assert m["peak_effort"][1] == pytest.approx(limit[1])  # the arm limit binds


@pytest.mark.parametrize("spec", SPECS[1:])
def test_l1_variants_saturate_during_the_lift_and_recover(spec):
    log, m = run(spec)
    limit = log.scenario["plant"]["effort_limit"][1]
    lift = (log.t >= 1.0) & (log.t < 2.5)
    saturated_ms = np.sum(np.isclose(np.abs(log.tau[lift, 1]), limit, atol=1e-6))
    assert saturated_ms >= 100  # at 1 kHz: at least 100 ms on the arm limit
    assert m["status"] == "ok"
    assert max(m["ss_error_mm"]) < 3.0
    if "@" in spec:
        assert m["qp_failures"] == 0 and m["qp_solve_us"][0] > 0.0


def test_feeding_the_command_instead_of_the_applied_force_winds_up(monkeypatch):
    class CommandFed(L1Cartesian):
        """The counterfactual: the predictor is told the command reached the plant."""

        def command(self, x, reference):
            cmd = super().command(x, reference)
            self._commanded = cmd.force
            return cmd

        def observe_applied(self, applied_force):
            super().observe_applied(self._commanded)

    def factory(name, s, design=None):
        return CommandFed(build.l1_design(s), build.kpd(s, 2), "pd")

    monkeypatch.setattr(build, "task_controller", factory)
    m = compute_metrics(simulate(load_scenario("paper-limits"), "l1pd"))
    assert m["status"] == "diverged" or max(m["ss_error_mm"]) > 50.0


def test_limits_below_the_gravity_load_are_rejected_before_running():
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-limits", ["plant.effort_limit=[30.0, 20.0]"])
    assert info.value.key == "plant.effort_limit" and "26.0 N m" in info.value.reason

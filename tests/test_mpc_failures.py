"""A force MPC that fails on every replan is said once: one warning line with the time and
the status (the later ones at DEBUG), and one run warning with the count, the first time
and the status (``metrics.json``: ``mpc_plans``, ``mpc_failures``)."""

from __future__ import annotations

import logging

import numpy as np

from scenarios.build import load_scenario
from scenarios.metrics import compute_metrics
from scenarios.runner import simulate
from wbc.legged.mpc import ConvexMPC, MPCPlan


def test_an_mpc_that_always_fails_is_one_warning_and_one_count(monkeypatch, caplog) -> None:
    def failing(self, *args, **kwargs) -> MPCPlan:
        n, feet = self.settings.horizon, 4
        return MPCPlan(np.zeros((n, feet, 3)), np.ones((n, feet), bool), np.zeros((n, 12)),
                       False, "PROXQP_PRIMAL_INFEASIBLE", 7, 1e-4)

    monkeypatch.setattr(ConvexMPC, "plan", failing)
    s = load_scenario("b1z1-walk-carry", ["duration=0.3", "gait.mpc.worker=false"])
    with caplog.at_level(logging.DEBUG, logger="wbc.legged.force_plan"):
        log = simulate(s, "pd")
    records = [r for r in caplog.records if "force MPC failed" in r.getMessage()]
    assert len(records) > 3  # a replan was attempted every step, each one failed
    assert [r.levelno for r in records] == [logging.WARNING] + [logging.DEBUG] * (
        len(records) - 1)
    assert "PROXQP_PRIMAL_INFEASIBLE" in records[0].getMessage()
    metrics = compute_metrics(log)
    assert metrics["mpc_failures"] == metrics["mpc_plans"] == len(records)
    said = [w for w in metrics["warnings"] if "force MPC" in w]
    assert len(said) == 1 and said[0].startswith(
        f"the force MPC failed on {len(records)} of {len(records)} plans (first arriving at "
        "t = ") and "PROXQP_PRIMAL_INFEASIBLE" in said[0], said


def test_a_walk_whose_plans_succeed_counts_them_and_says_nothing() -> None:
    s = load_scenario("b1z1-walk-carry", ["duration=0.3"])
    metrics = compute_metrics(simulate(s, "pd"))
    assert metrics["mpc_failures"] == 0 and metrics["mpc_plans"] >= 10
    assert not [w for w in metrics["warnings"] if "force MPC" in w]

"""Fault and uncertainty keys reach the simulation as documented."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios import build, models
from scenarios.build import load_scenario
from scenarios.checks import controller_reports
from scenarios.runner import simulate


def _run(controller: str, *overrides: str):
    return simulate(load_scenario("paper-fig4", ("duration=3.0", *overrides)), controller)


def test_actuator_delay_shifts_the_applied_efforts():
    plain = _run("pd")
    delayed = _run("pd", "faults.actuator_delay_steps=5")
    np.testing.assert_array_equal(delayed.tau[:5], 0.0)  # nothing arrives before 5 ms
    # The first command reaches the plant exactly 5 steps late.
    np.testing.assert_allclose(delayed.tau[5], plain.tau[0], atol=1e-12)


def test_actuator_delay_margin_of_the_check_holds_in_simulation():
    s = load_scenario("paper-fig4")
    margin = controller_reports(s, ["l1pd"])["l1pd"].to_dict()
    steps = round(next(c["value"] for c in margin["checks"] if c["name"] == "delay_margin")
                  / s.controller.control_period)
    assert steps == 20
    assert _run("l1pd", f"faults.actuator_delay_steps={steps - 1}").status == "ok"
    assert _run("l1pd", f"faults.actuator_delay_steps={steps + 2}").status == "diverged"


def test_applied_force_travels_with_the_delayed_efforts():
    log = _run("pd", "faults.actuator_delay_steps=5", "plant.effort_limit=[30.0, 40.0]")
    jac = np.array([[1.0, -0.15], [0.0, 0.3 * np.cos(np.pi / 6)]])  # J at the start
    np.testing.assert_allclose(log.u_applied[:5], 0.0)
    np.testing.assert_allclose(jac.T @ log.u_applied[5], log.tau[5], atol=1e-9)


def test_sensor_delay_feeds_old_samples():
    log = _run("pd", "faults.sensor_delay_steps=7", "noise.position_std=1e-3")
    np.testing.assert_allclose(log.X_measured[:7], np.tile(log.X[0], (7, 1)), atol=5e-3)
    # With delay d, the measured sample at step k is the noisy sample of step k - d:
    # the noise-free part therefore lags the true state by d steps.
    lag = log.X_measured[107:, 1] - log.X[100:-7, 1]  # velocity channel has no noise
    assert np.max(np.abs(lag)) < 1e-12


def test_dropout_holds_the_last_sample():
    log = _run("pd", "faults.dropout_probability=0.5", "noise.position_std=1e-3")
    held = np.all(np.diff(log.X_measured, axis=0) == 0.0, axis=1)
    assert 0.4 < held.mean() < 0.6


def test_step_push_and_model_errors():
    s = load_scenario("paper-fig4", ["disturbance.step_amplitude=10", "disturbance.step_time=1",
                                     "controller.model_mass_error=0.2",
                                     "controller.model_gravity_error=-0.1"])
    push = build.push(s)
    assert push(0.5)[0] == 0.0 and push(1.5)[0] == pytest.approx(10.0)
    p = models.controller_params(s)
    assert p.base_mass == pytest.approx(0.85 * 1.2) and p.gravity == pytest.approx(9.81 * 0.9)
    assert models.plant_params(s).base_mass == pytest.approx(0.85)

"""The paper's claims, in numbers, on the five figure scenarios (docs/paper.md, "Results")."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from scenarios.build import load_scenario
from scenarios.metrics import compute_metrics
from scenarios.runner import simulate

G = 9.81
M_A, L_A = 0.4, 0.5


@functools.cache
def metrics(scenario: str, controller: str, *overrides: str) -> dict:
    return compute_metrics(simulate(load_scenario(scenario, overrides), controller))


@pytest.mark.parametrize(("scenario", "object_mass"), [("paper-fig4", 5.0), ("paper-fig5", 10.0)])
def test_pd_steady_state_z_error_is_the_gravity_sag(scenario, object_mass):
    expected_mm = (M_A * L_A + object_mass) * G / 1000.0 * 1e3  # F_z / k_p
    ss_x, ss_z = metrics(scenario, "pd")["ss_error_mm"]
    assert ss_z == pytest.approx(expected_mm, rel=0.10)
    assert ss_x < 1.0


def test_pd_oscillates_under_the_slow_push():
    calm = metrics("paper-fig4", "pd")["ss_error_mm"][0]
    pushed = metrics("paper-fig7", "pd")["ss_error_mm"][0]
    assert calm < 0.1 and pushed > 5.0  # mean |x error| of a visible oscillation


def test_l1_alone_removes_the_offset_with_a_slow_transient():
    l1 = metrics("paper-fig3", "l1")
    assert max(l1["ss_error_mm"]) < 3.0
    assert l1["max_error_mm"] >= 5.0 * metrics("paper-fig4", "l1pd")["max_error_mm"]


@pytest.mark.parametrize("scenario", ["paper-fig4", "paper-fig5", "paper-fig6", "paper-fig7"])
def test_l1pd_tracks_every_case_with_the_same_gains(scenario):
    m = metrics(scenario, "l1pd")
    assert m["status"] == "ok"
    assert max(m["ss_error_mm"]) < 3.0
    assert m["rms_error_mm"] < 6.0
    assert m["rms_error_mm"] < 0.2 * metrics(scenario, "pd")["rms_error_mm"]


def test_l1pd_residual_offset_is_a_m_stiffness_and_feedforward_removes_it():
    # L1+PD settles where K_PD e = m_hat * (A_m stiffness) * x: e = 5 x / 1000 per axis.
    final = np.array([0.2598 + 0.20, 0.15 + 0.05])
    np.testing.assert_allclose(metrics("paper-fig4", "l1pd")["ss_error_mm"],
                               5.0 * final / 1000.0 * 1e3 * 1000.0 / 1005.0, rtol=0.02)
    assert max(metrics("paper-fig4", "l1pd_ff")["ss_error_mm"]) < 0.5


def test_relative_degree_two_filter_cuts_the_effort_noise():
    d1 = metrics("paper-noise", "l1pd", "controller.l1.filter=integrator")
    d2 = metrics("paper-noise", "l1pd", "controller.l1.filter=second_order")
    # 0.1 mm of position noise reaches the force through the K m_hat = 250 feedthrough
    # and the adaptation gain (about 25 kN/m): newtons of force noise with D = 1/s
    # (measured 3.5 N std on the base force). The default w_f = 2K = 100 rad/s removes
    # the feedthrough (C(s) Butterworth, same 50 rad/s scale): measured 1.8 N. What is
    # left comes through sigma1, which any filter of this bandwidth passes.
    assert d1["effort_std"][0] > 1.0
    assert d2["effort_std"][0] < 0.6 * d1["effort_std"][0]
    assert d2["effort_std"][1] < 0.6 * d1["effort_std"][1]
    assert max(d2["ss_error_mm"]) < 3.0

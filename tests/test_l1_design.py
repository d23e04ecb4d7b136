"""The L1 design: adaptation law identities, K_g, the filter realization, bad designs."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg

from l1 import L1Design, L1DesignError, paper_design, second_order_filter
from l1.controller import L1AdaptiveController


def _freq(sys: control.StateSpace, s: complex) -> np.ndarray:
    a, b, c, d = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    return c @ np.linalg.solve(s * np.eye(a.shape[0]) - a, b) + d


def _defining_formula(design: L1Design, d_of_s, s: complex) -> np.ndarray:
    """(sigma1, sigma2, drive) -> u evaluated from the definitions at one s."""
    n, m = design.n, design.m
    res = np.linalg.inv(s * np.eye(n) - design.a_m)
    h_m, h_um = design.c @ res @ design.b_m, design.c @ res @ design.b_um
    kd = design.k * d_of_s(s)
    g = -np.linalg.solve(np.eye(m) + kd @ design.omega0, kd)
    p = np.linalg.solve(h_m, h_um) if design.use_eta2m else np.zeros((m, n - m))
    return np.hstack([g, g @ p, -g])


def test_phi_is_the_integral_of_the_matrix_exponential():
    d = paper_design()
    a, ts = d.a_m, d.adaptation_period
    expected = np.linalg.solve(a, scipy.linalg.expm(a * ts) - np.eye(4))
    np.testing.assert_allclose(d.phi, expected, atol=1e-14)


def test_adaptation_cancels_the_prediction_error_one_period_ahead():
    # With sigma = Gamma Xtilde and no uncertainty:
    # Xtilde(T_s) = e^{A T_s} Xtilde + Phi B sigma = 0.
    d = paper_design()
    rng = np.random.default_rng(0)
    for _ in range(5):
        xt = rng.normal(size=4)
        after = scipy.linalg.expm(d.a_m * d.adaptation_period) @ xt + d.phi @ d.b @ (
            d.adaptation_gain @ xt)
        np.testing.assert_allclose(after, 0.0, atol=1e-10)


def test_paper_constants():
    d = paper_design(5.0)
    np.testing.assert_allclose(d.k_g, 5.0 * np.eye(2), atol=1e-12)
    np.testing.assert_array_equal(d.b_um, [[1, 0], [0, 0], [0, 1], [0, 0]])
    # sigma2 reaches the force command with gain K m_hat = 250 (docs/architecture.md,
    # "The known weakness of D(s) = 1/s").
    np.testing.assert_allclose(d.control_law.D[:, 2:4], -250.0 * np.eye(2), atol=1e-9)
    assert d.control_law.nstates == 2  # minimal: one pole at -K per axis


@pytest.mark.parametrize("filter_kind", ["integrator", "second_order"])
@pytest.mark.parametrize("eta2m", [True, False])
def test_filter_realization_matches_its_transfer_function(filter_kind, eta2m):
    if filter_kind == "integrator":
        design = paper_design(use_eta2m=eta2m)

        def d_of_s(s):
            return 1.0 / s
    else:
        design = paper_design(d=second_order_filter(200.0), use_eta2m=eta2m)

        def d_of_s(s):
            return 200.0 / (s * (s + 200.0))
    for w in (0.1, 1.0, 7.0, 50.0, 300.0):
        s = 1j * w
        np.testing.assert_allclose(_freq(design.control_law, s), _defining_formula(
            design, d_of_s, s), rtol=1e-8, atol=1e-9)
    if filter_kind == "second_order":
        np.testing.assert_allclose(design.control_law.D, 0.0, atol=1e-12)  # strictly proper


def test_filter_realization_generic_three_state_two_input_design():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3, 3))
    a -= (np.max(np.linalg.eigvals(a).real) + 1.0) * np.eye(3)
    b_m = rng.normal(size=(3, 2))
    b_um = rng.normal(size=(3, 1))
    c = rng.normal(size=(2, 3))
    k = np.array([[30.0, 5.0], [0.0, 40.0]])
    # D(s) of relative degree 2 keeps K D H_m^-1 H_um proper for any H_m here.
    design = L1Design(a_m=a, b_m=b_m, b_um=b_um, c=c, k=k, d=second_order_filter(150.0))
    for w in (0.3, 3.0, 30.0):
        s = 1j * w
        np.testing.assert_allclose(
            _freq(design.control_law, s),
            _defining_formula(design, lambda s: 150.0 / (s * (s + 150.0)), s), rtol=1e-6,
            atol=1e-8)


def test_discrete_filter_is_exact_for_piecewise_constant_inputs():
    # Zero-order hold: at the sample instants the discrete filter reproduces the
    # continuous one driven by a staircase input (reference: the same continuous
    # system stepped exactly with 100 times smaller steps).
    design = paper_design(d=second_order_filter(200.0))
    law, lawd = design.control_law, design.control_law_discrete
    fine = control.c2d(law, design.control_period / 100, method="zoh")
    rng = np.random.default_rng(1)
    inputs = rng.normal(size=(50, law.ninputs))
    x, xf = np.zeros(lawd.nstates), np.zeros(fine.nstates)
    for u in inputs:
        y_d = lawd.C @ x + lawd.D @ u
        y_f = fine.C @ xf + fine.D @ u
        np.testing.assert_allclose(y_d, y_f, rtol=1e-9, atol=1e-9)
        x = lawd.A @ x + lawd.B @ u
        for _ in range(100):
            xf = fine.A @ xf + fine.B @ u


def test_filter_stays_bounded_when_the_actuator_delivers_nothing():
    # Saturation to zero: the predictor is told nothing was applied, so sigma stays at
    # the true (zero) uncertainty and the filter output converges to the unsaturated
    # command (the drive) instead of integrating the deficit.
    ctrl = L1AdaptiveController(paper_design())
    ctrl.reset(np.zeros(4))
    outputs = []
    for _ in range(3000):
        step = ctrl.compute(np.zeros(4), np.array([10.0, -4.0]))
        outputs.append(step.u.copy())
        ctrl.commit(np.zeros(2))
    np.testing.assert_allclose(outputs[-1], [10.0, -4.0], rtol=1e-6)
    np.testing.assert_allclose(ctrl.sigma, 0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"a_m": np.kron(np.eye(2), [[0.0, 1.0], [1.0, -1.4]])}, "a_m"),
        ({"k": np.eye(3)}, "k"),
        ({"adaptation_period": 0.0105}, "adaptation_period"),
        ({"b_um": np.zeros((4, 2))}, "b_um"),
    ],
)
def test_bad_designs_name_the_field(overrides, field):
    with pytest.raises(L1DesignError) as info:
        paper_design(**overrides)
    assert info.value.field == field


def test_improper_control_law_is_reported():
    # Report instead of building a wrong filter.
    # Chain x1 -> x2 -> x3 = y, each 1/(s+1): H_m = 1/(s+1)^3 and, for sigma2 entering
    # x3, H_um = 1/(s+1), so H_m^-1 H_um = (s+1)^2 and K/(s+K) (s+1)^2 is improper.
    a = -np.eye(3) + np.diag([1.0, 1.0], -1)
    b_m = np.array([[1.0], [0.0], [0.0]])
    b_um = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    c = np.array([[0.0, 0.0, 1.0]])
    with pytest.raises(L1DesignError, match="improper"):
        _ = L1Design(a_m=a, b_m=b_m, b_um=b_um, c=c, k=np.eye(1)).control_law

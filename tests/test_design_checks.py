"""Static L1 design checks, the L1 norm and the paper's criterion eq. (26)."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
from scipy.integrate import quad

from l1.checks import criterion_26, design_report, l1_norm, static_checks
from l1.design import paper_design
from l1.errors import L1DesignError
from l1.filters import second_order_filter

K_PD = np.array([[1000.0, 100.0, 0.0, 0.0], [0.0, 0.0, 1000.0, 100.0]])


def _second_order_l1(zeta: float, w: float) -> float:
    """Closed form ||w^2 / (s^2 + 2 zeta w s + w^2)||_L1 for zeta < 1.

    h(t) = (w^2 / w_d) e^{-zeta w t} sin(w_d t); the integral over each half period
    shrinks by r = exp(-zeta w pi / w_d), which sums to (1 + r) / (1 - r).
    """
    wd = w * np.sqrt(1.0 - zeta**2)
    r = np.exp(-zeta * w * np.pi / wd)
    return (1.0 + r) / (1.0 - r)


@pytest.mark.parametrize("a", [0.3, 2.0, 50.0])
def test_l1_norm_first_order(a: float) -> None:
    assert l1_norm(control.ss(control.tf([1.0], [1.0, a]))) == pytest.approx(1.0 / a, rel=1e-9)


@pytest.mark.parametrize(("zeta", "w"), [(0.7, 1.0), (0.05, 3.0), (0.2, 40.0)])
def test_l1_norm_second_order_closed_form(zeta: float, w: float) -> None:
    sys = control.ss(control.tf([w * w], [1.0, 2.0 * zeta * w, w * w]))
    assert l1_norm(sys) == pytest.approx(_second_order_l1(zeta, w), rel=5e-8)
    # The L1 norm is well above the DC gain of 1 for light damping.
    assert l1_norm(sys) > 1.0


def test_l1_norm_sign_changing_with_zero_against_brute_force() -> None:
    # (s - 1) / (s^2 + 0.4 s + 4): h(0) = 1 > 0, DC gain -1/4, many sign changes.
    sys = control.ss(control.tf([1.0, -1.0], [1.0, 0.4, 4.0]))
    wd = np.sqrt(4.0 - 0.04)

    def h(t: float) -> float:
        return np.exp(-0.2 * t) * (np.cos(wd * t) + (-1.0 - 0.2) / wd * np.sin(wd * t))

    t = np.linspace(0.0, 250.0, 2_000_001)
    brute = np.trapezoid(np.abs(h(t)), t)
    assert l1_norm(sys) == pytest.approx(brute, rel=1e-6)
    assert l1_norm(sys) > 0.25 + 0.5  # far above |H(0)|


def test_l1_norm_mimo_rows_and_feedthrough() -> None:
    g = control.tf([[[1.0], [2.0]], [[3.0], [0.0]]], [[[1.0, 1.0], [1.0, 2.0]],
                                                      [[1.0, 3.0], [1.0]]])
    sys = control.ss(g)
    sys = control.ss(sys.A, sys.B, sys.C, np.array([[0.0, 0.0], [0.0, -2.5]]))
    # row 1: 1 + 1 = 2; row 2: 1 + 2.5 = 3.5
    assert l1_norm(sys) == pytest.approx(3.5, rel=1e-9)


def test_l1_norm_unstable_is_infinite_and_static_is_feedthrough() -> None:
    assert l1_norm(control.ss(control.tf([1.0], [1.0, -1.0]))) == float("inf")
    assert l1_norm(control.ss([], [], [], [[2.0, -3.0], [1.0, 1.0]])) == pytest.approx(5.0)


def test_paper_design_static_checks() -> None:
    design = paper_design()
    checks = {c.name: c for c in static_checks(design)}
    assert all(c.passed for c in checks.values())
    np.testing.assert_allclose(checks["a_m_hurwitz"].value.real, -0.7)
    assert checks["controllable"].value == 4
    np.testing.assert_allclose(checks["k_g_finite"].value, 5.0 * np.eye(2), atol=1e-12)
    # C(s) = 50 omega / (s + 50 omega): the slowest pole over omega in [0.5, 2] is -25.
    assert checks["filter_loop_stable"].value == pytest.approx(-25.0)
    assert checks["c0_identity"].value < 1e-12


def test_filter_loop_check_catches_wrong_sign_gain() -> None:
    checks = {c.name: c for c in static_checks(paper_design(k=-50.0 * np.eye(2)))}
    assert not checks["filter_loop_stable"].passed


def test_eq26_for_paper_constants_within_independent_bounds() -> None:
    """Bounds derived without l1_norm.

    Per axis the position row of H_xm C K_PD is [1000, 100] / m_hat h1 C = [200, 20] h1 C
    and the velocity row is [200, 20] s h1 C, with h1 = 1 / (s^2 + 1.4 s + 1) and
    C = 50 / (s + 50). ||C||_L1 = 1 (positive impulse response) gives
    value <= 220 max(||h1||, ||s h1||); h1 C = h1 - (s h1) / (s + 50) gives
    value >= 220 (||h1|| - ||s h1|| / 50).
    """
    wd = np.sqrt(1.0 - 0.49)
    h1 = _second_order_l1(0.7, 1.0)

    def sh1(t: float) -> float:
        return abs(np.exp(-0.7 * t) * (np.cos(wd * t) - 0.7 / wd * np.sin(wd * t)))

    sh1_norm = sum(quad(sh1, a, b, limit=200)[0] for a, b in [(0, 2), (2, 8), (8, 60)])
    lower = 220.0 * (h1 - sh1_norm / 50.0)
    upper = 220.0 * max(h1, sh1_norm)
    value = criterion_26(paper_design(), K_PD)
    assert 236.0 < lower <= value <= upper < 241.3
    assert value == pytest.approx(241.2058, abs=1e-3)


def test_eq26_second_order_filter_is_still_far_above_one() -> None:
    value = criterion_26(paper_design(d=second_order_filter(200.0)), K_PD)
    assert 220.0 < value < 245.0


def test_report_says_eq26_is_only_sufficient() -> None:
    report = design_report(paper_design(), K_PD, "pd", None)
    eq26 = report.get("eq26_l1_norm")
    assert eq26 is not None and not eq26.passed
    assert "sufficient" in report.verdict()
    text = report.format()
    assert len(text.splitlines()) == len(report.checks) + 3  # header, rows, blank, verdict
    json.dumps(report.to_dict())
    # L1 alone: eq. (26) does not apply (no PD feedback) and everything else passes.
    alone = design_report(paper_design(), K_PD, "kg", None)
    assert alone.get("eq26_l1_norm") is None and alone.passed


def test_bad_input_raises_design_error() -> None:
    with pytest.raises(L1DesignError) as err:
        criterion_26(paper_design(), np.ones((2, 3)))
    assert err.value.field == "k_pd"
    with pytest.raises(L1DesignError) as err:
        design_report(paper_design(), K_PD, "pd", None, omega_range=(2.0, 0.5))
    assert err.value.field == "omega_range"
    with pytest.raises(L1DesignError):
        design_report(None, None, None, None)

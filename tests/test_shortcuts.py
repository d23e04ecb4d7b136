"""The exact shortcuts of wbc.qp.shortcuts are exact: on random QPs and on QPs recorded from
qp_wbc, every accepted shortcut meets the KKT conditions and equals a cold exact solve."""

from __future__ import annotations

import collections

import numpy as np
import pytest
import qpsolvers
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc.qp.problem import DenseQP
from wbc.qp.shortcuts import equality_optimum, reference_optimum, solve_with_shortcuts
from wbc.qp.solvers import ProxsuiteSolver


def exact(qp: DenseQP) -> np.ndarray:
    """A cold solve by an active-set method (daqp through qpsolvers), tight tolerances."""
    rows_u, rows_l = np.isfinite(qp.u), np.isfinite(qp.l)
    g_mat = np.vstack([qp.C[rows_u], -qp.C[rows_l]]) if qp.n_in else None
    h_vec = np.concatenate([qp.u[rows_u], -qp.l[rows_l]]) if qp.n_in else None
    if g_mat is not None and not g_mat.shape[0]:
        g_mat = h_vec = None
    a_eq, b_eq = (qp.A, qp.b) if qp.n_eq else (None, None)
    x = qpsolvers.solve_qp(qp.H, qp.g, g_mat, h_vec, a_eq, b_eq, qp.lb, qp.ub, solver="daqp",
                           primal_tol=1e-12, dual_tol=1e-12)
    assert x is not None
    return x


def kkt_residual(qp: DenseQP, x: np.ndarray, active_tol: float = 1e-9) -> float:
    """The stationarity residual |H x + g + A^T y + C_act^T z + w_act| minimized over the
    multipliers of the equalities and of the constraints active at x, relative to 1 + |g|."""
    columns = [qp.A.T] if qp.n_eq else []
    cx = qp.C.dot(x)
    active = (np.abs(cx - qp.l) <= active_tol) | (np.abs(cx - qp.u) <= active_tol)
    if active.any():
        columns.append(qp.C[active].T)
    box = (np.abs(x - qp.lb) <= active_tol) | (np.abs(x - qp.ub) <= active_tol)
    if box.any():
        columns.append(np.eye(qp.n)[:, box])
    gradient = qp.H.dot(x) + qp.g
    if columns:
        basis = np.hstack(columns)
        gradient = gradient - basis.dot(np.linalg.lstsq(basis, gradient, rcond=None)[0])
    return float(np.max(np.abs(gradient))) / (1.0 + float(np.max(np.abs(qp.g))))


def random_qp(rng: np.random.Generator, n: int, n_eq: int, n_in: int, slack: float,
              fixed: int) -> tuple[DenseQP, np.ndarray]:
    """A QP whose unconstrained-by-inequalities optimum is x_ref, with inequality and box
    constraints ``slack`` away from it (negative: they cut it off); ``fixed`` entries have
    lb = ub."""
    qp = DenseQP.zeros(n, n_eq, n_in)
    m = rng.standard_normal((n + 2, n))
    qp.H[:] = m.T @ m + 1e-3 * np.eye(n)
    x_ref = rng.standard_normal(n)
    x_ref[:fixed] = 0.0
    qp.A[:] = rng.standard_normal((n_eq, n))
    qp.b[:] = qp.A.dot(x_ref)
    y = rng.standard_normal(n_eq)
    qp.g[:] = -qp.H.dot(x_ref) - qp.A.T.dot(y) * (rng.random() < 0.5)
    qp.C[:] = rng.standard_normal((n_in, n))
    cx = qp.C.dot(x_ref)
    qp.l[:] = cx - abs(slack) - rng.random(n_in)
    qp.u[:] = cx + slack + rng.random(n_in) * (slack > 0)
    qp.lb[:] = x_ref - 5.0
    qp.ub[:] = x_ref + 5.0
    qp.lb[:fixed] = qp.ub[:fixed] = 0.0
    return qp, x_ref


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(2, 12), n_eq=st.integers(0, 3),
       n_in=st.integers(0, 6), slack=st.sampled_from([1.0, 0.1, -0.3]),
       fixed=st.integers(0, 2))
def test_an_accepted_shortcut_is_the_exact_optimum(seed, n, n_eq, n_in, slack, fixed):
    rng = np.random.default_rng(seed)
    n_eq = min(n_eq, n - fixed - 1)
    qp, x_ref = random_qp(rng, n, max(n_eq, 0), n_in, slack, fixed)
    result = solve_with_shortcuts(qp, x_ref)
    if result is None:
        return  # the backend's turn
    assert result.success and result.status in ("reference", "equality")
    assert qp.max_violation(result.x) <= 1e-9
    assert kkt_residual(qp, result.x) <= 1e-8
    np.testing.assert_allclose(result.x, exact(qp), atol=1e-8 * (1 + np.abs(x_ref).max()))


def test_the_reference_is_refused_when_a_bound_cuts_it_off_or_it_is_not_stationary():
    rng = np.random.default_rng(3)
    qp, x_ref = random_qp(rng, 6, 2, 4, 1.0, 0)
    qp.g[:] = -qp.H.dot(x_ref)  # stationary
    assert reference_optimum(qp, x_ref)
    assert not reference_optimum(qp, x_ref + 1e-6)  # not stationary
    qp.ub[0] = x_ref[0] - 1e-6  # a bound cuts it off by 1e-6
    assert not reference_optimum(qp, x_ref)
    x = equality_optimum(qp)
    assert x is not None and solve_with_shortcuts(qp, x_ref) is None  # both cut off


def _recorded(name: str, ticks: int) -> list[tuple[DenseQP, np.ndarray | None, str]]:
    """(QP, x_ref, path) of the first ``ticks`` ticks of an l1pd run of ``name``: the path
    is the allocator's (on a "reference" tick decided from the tick's arrays, with no QP
    assembled), the QP is built for the record."""
    from scenarios.build import load_scenario
    from scenarios.replay import replay

    run = replay(load_scenario(name, [f"duration={ticks / 1000 + 0.2}"]))
    alloc = run.allocator
    out = []
    for _, _, result in run.ticks(0, ticks):
        # the QP of the tick (a "reference" tick proved x_ref optimal without building it)
        qp = alloc.formulation_qp()
        copy = DenseQP.zeros(qp.n, qp.n_eq, qp.n_in)
        for field in ("H", "g", "A", "b", "C", "l", "u", "lb", "ub"):
            getattr(copy, field)[:] = getattr(qp, field)
        x_ref = alloc.reference_solution()
        out.append((copy, None if x_ref is None else x_ref.copy(), result.info["path"]))
    return out


@pytest.mark.parametrize(("name", "ticks", "step"), [("b1z1-reach", 1200, 60),
                                                     ("b1z1-walk-carry", 900, 15)])
def test_recorded_qp_wbc_ticks_take_exact_shortcuts(name: str, ticks: int, step: int) -> None:
    recorded = _recorded(name, ticks)
    paths = collections.Counter(path for _, _, path in recorded)
    if name == "b1z1-reach":  # standing: the consistent reference is the optimum throughout
        assert paths == {"reference": ticks}
    else:  # walking: the KKT solve on most ticks, the QP on the rest
        assert paths["equality"] > 0.6 * ticks and paths["qp"] > 0
    backend = ProxsuiteSolver(initial_guess="equality")  # as qp_wbc sets it up
    for qp, x_ref, path in recorded[::step]:
        truth = exact(qp)
        result = solve_with_shortcuts(qp, x_ref)
        assert (result.status if result else "qp") == path
        scale = 1.0 + np.abs(truth).max()
        if result is not None:  # exact
            assert kkt_residual(qp, result.x) <= 1e-8
            np.testing.assert_allclose(result.x, truth, atol=1e-8 * scale)
        else:  # ProxSuite from the equality-constrained guess: within 1e-5 of the optimum
            np.testing.assert_allclose(backend.solve(qp).x, truth, atol=1e-5 * scale)


@pytest.fixture(scope="module")
def standing_state():
    """A b1z1-reach state mid-ramp (tick 1500 of an l1pd run) and its tool command."""
    from scenarios.build import load_scenario
    from scenarios.runner import simulate

    s = load_scenario("b1z1-reach", ["duration=1.51"])
    log = simulate(s, "l1pd")
    return log.q[1500], log.v[1500], log.u[1500]


@settings(max_examples=25, deadline=None)
@given(max_normal=st.floats(160.0, 400.0), friction=st.floats(0.01, 0.8),
       min_normal=st.floats(0.0, 150.0))
def test_the_reference_check_decides_as_the_assembled_qp(standing_state, max_normal: float,
                                                         friction: float,
                                                         min_normal: float) -> None:
    """Whether the reference is taken without assembling the QP agrees with the assembled
    QP's own shortcut test, where bounds and cones bind or not (a stance foot carries
    ~150 N): no false "reference", and the path's solution is the QP's optimum."""
    from scenarios import build, models
    from scenarios.build import load_scenario

    q, v, force = standing_state
    s = load_scenario("b1z1-reach", [f"controller.wbc.max_normal_force={max_normal}",
                                     f"controller.wbc.friction={friction}",
                                     f"controller.wbc.min_normal_force={min_normal}"])
    robot = models.controller_robot(s)
    alloc = build.allocator(s, controller="l1pd")
    alloc.reset(robot)
    result = alloc.allocate(force, robot.kinematics(q, v, 1.5))
    qp = alloc.formulation_qp()
    assembled = solve_with_shortcuts(qp, alloc.reference_solution())
    assert (result.info["path"] == "reference") == (
        assembled is not None and assembled.status == "reference")
    if result.info["path"] in ("reference", "equality"):  # exact
        truth = exact(qp)
        x = alloc.last_solution.x
        np.testing.assert_allclose(x, truth, atol=1e-8 * (1.0 + np.abs(truth).max()))


@pytest.mark.parametrize(("overrides", "reference"), [
    ((), True),
    (("controller.wbc.friction=0.01",), False),  # the pyramid cuts off f_ref's tangential part
    (("controller.wbc.max_normal_force=120",), False),  # a foot carries more than 120 N
])
def test_the_reference_is_taken_only_where_nothing_binds(standing_state, overrides,
                                                         reference: bool) -> None:
    from scenarios import build, models
    from scenarios.build import load_scenario

    q, v, force = standing_state
    s = load_scenario("b1z1-reach", list(overrides))
    robot = models.controller_robot(s)
    alloc = build.allocator(s, controller="l1pd")
    alloc.reset(robot)
    result = alloc.allocate(force, robot.kinematics(q, v, 1.5))
    assert (result.info["path"] == "reference") is reference
    assert alloc.formulation_qp().max_violation(alloc.last_solution.x) <= 1e-6

"""The hot-path solves of robots.linalg give numpy's answers (they are only faster)."""

from __future__ import annotations

import numpy as np
import pytest

from robots.linalg import least_squares, spd_solve

RNG = np.random.default_rng(7)


@pytest.mark.parametrize("n, k", [(3, None), (6, 4), (24, None)])
def test_spd_solve_matches_numpy_on_positive_definite_systems(n: int, k: int | None) -> None:
    root = RNG.standard_normal((n, n))
    a = root @ root.T + 0.1 * np.eye(n)
    b = RNG.standard_normal(n if k is None else (n, k))
    x = spd_solve(a, b)
    assert x.shape == b.shape
    np.testing.assert_allclose(a @ x, b, atol=1e-10 * np.abs(b).max())
    np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-10, atol=1e-12)


def test_spd_solve_answers_indefinite_systems_and_refuses_singular_ones() -> None:
    a = np.diag([2.0, -1.0, 4.0])  # symmetric, not positive definite: the LU solve answers
    np.testing.assert_allclose(spd_solve(a, np.array([2.0, 3.0, 2.0])), [1.0, -3.0, 0.5])
    with pytest.raises(np.linalg.LinAlgError):
        spd_solve(np.zeros((2, 2)), np.ones(2))


@pytest.mark.parametrize("shape, rank", [((6, 6), 6), ((6, 6), 5), ((6, 12), 6),
                                         ((6, 9), 5), ((9, 4), 4)])
def test_least_squares_is_numpys_least_norm_solution(shape: tuple[int, int], rank: int
                                                     ) -> None:
    m, n = shape
    a = RNG.standard_normal((m, rank)) @ RNG.standard_normal((rank, n))
    b = RNG.standard_normal(m)
    x = least_squares(a, b)
    # numpy and scipy may link different LAPACK builds: equal to rounding, not bit for bit
    np.testing.assert_allclose(x, np.linalg.lstsq(a, b, rcond=None)[0], rtol=1e-10, atol=1e-12)
    # least squares: the residual is orthogonal to the range of a; least norm: x in a's rows
    np.testing.assert_allclose(a.T @ (a @ x - b), 0.0, atol=1e-10)
    if rank < n:
        null = np.linalg.svd(a)[2][rank:]
        np.testing.assert_allclose(null @ x, 0.0, atol=1e-10)


def test_least_squares_takes_the_svd_near_rank_loss() -> None:
    """Two point feet cannot carry a moment about the line through them: the 6 x 6 map of
    their forces to the trunk's wrench has rank 5, and a nearly collinear third foot makes
    a a^T badly conditioned. The Cholesky path must not answer there (it would return
    rounding noise amplified by 1 / rcond); the answer stays numpy's least-norm one."""
    def stance(feet: np.ndarray) -> np.ndarray:  # -J_c,base^T columns of point feet
        cols = []
        for p in feet:
            skew = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
            cols.append(np.vstack([np.eye(3), skew]))
        return np.hstack(cols)
    b = RNG.standard_normal(6)
    two = stance(np.array([[0.3, 0.2, -0.5], [-0.3, -0.2, -0.5]]))
    nearly = stance(np.array([[0.3, 0.2, -0.5], [-0.3, -0.2, -0.5], [0.0, 1e-7, -0.5]]))
    for a in (two, nearly):
        x = least_squares(a, b)
        np.testing.assert_allclose(x, np.linalg.lstsq(a, b, rcond=None)[0], rtol=1e-8,
                                   atol=1e-10)

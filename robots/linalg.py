"""Small dense solves on the per-tick paths, through scipy's LAPACK (loaded on first use,
not at CLI start).

``numpy.linalg.solve`` costs about 15 us on a 24 x 24 system here, most of it Python
overhead; the LAPACK wrapper costs a few. Only the symmetric positive definite case is
wrapped: it is the one a controller meets (a mass matrix, J M^-1 J^T, A W A^T).
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np


@cache
def lapack() -> Any:
    """``scipy.linalg.lapack``, imported once."""
    from scipy.linalg import lapack as module

    return module


def spd_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with ``a x = b`` for a SYMMETRIC ``a`` (n, n), normally positive definite; ``b``
    (n,) or (n, k).

    One Cholesky solve (LAPACK ``dposv``, which reads only the lower triangle: a
    non-symmetric ``a`` gets a wrong answer). When ``a`` is not numerically positive
    definite the LU solve of ``numpy.linalg.solve`` answers instead (and raises
    ``LinAlgError`` for a singular ``a``), so for any symmetric ``a`` the result is that of
    ``numpy.linalg.solve`` up to rounding.
    """
    _, x, info = lapack().dposv(a, b, lower=1)
    if info != 0:
        return np.linalg.solve(a, b)
    return x


NORMAL_EQUATIONS_RCOND = 1e-6
"""Least-norm solves of a wide ``a`` use the normal equations ``a a^T`` only when LAPACK
estimates their reciprocal condition number at least this (the answer then differs from
the SVD's by about eps / rcond, 1e-10 relative at worst); below it, and for a rank
deficient ``a``, the SVD solve answers."""


def least_squares(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least-norm least-squares x of ``a x = b`` for ``a`` (m, n) and ``b`` (m,): what
    ``numpy.linalg.lstsq(a, b, rcond=None)[0]`` returns, rank deficient ``a`` included.

    A wide ``a`` (m <= n) of full row rank, well conditioned (a stance of three or more
    feet carrying a wrench), is solved as ``a^T (a a^T)^-1 b``: one Cholesky solve and a
    condition estimate, a few microseconds. Otherwise (tall, rank deficient, or
    ``a a^T`` worse conditioned than :data:`NORMAL_EQUATIONS_RCOND`) the SVD routine of
    numpy's lstsq, LAPACK ``dgelsd`` with its cut-off eps max(m, n), answers, its
    workspace sized once per shape."""
    m, n = a.shape
    if m <= n:
        gram = a.dot(a.T)
        factor, y, info = lapack().dposv(gram, b)
        if info == 0:
            # the trace stands in for the 1-norm (between 1/sqrt(m) and m times it; the
            # condition estimate is only compared with a threshold far from the cases met)
            rcond, info = lapack().dpocon(factor, gram.trace())
            if info == 0 and rcond >= NORMAL_EQUATIONS_RCOND:
                return a.T.dot(y)
    work, iwork = _gelsd_workspace(m, n)
    rhs = np.zeros((max(m, n), 1))
    rhs[:m, 0] = b
    x, _, _, info = lapack().dgelsd(a, rhs, work, iwork, np.finfo(float).eps * max(m, n))
    if info != 0:
        raise np.linalg.LinAlgError(f"least squares did not converge (LAPACK dgelsd info "
                                    f"{info})")
    return x[:n, 0]


@cache
def _gelsd_workspace(m: int, n: int) -> tuple[int, int]:
    work, iwork, info = lapack().dgelsd_lwork(m, n, 1, -1)
    if info != 0:
        raise np.linalg.LinAlgError(f"LAPACK dgelsd_lwork({m}, {n}) failed with info {info}")
    return int(work), int(iwork)

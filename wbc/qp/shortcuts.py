"""Exact shortcuts before a QP solve: the optimum found without an iterative solver when
the constraints that bind are known.

For a strictly convex QP (H positive definite) the optimum is unique, and a point that
meets the KKT conditions is it. Two cheap candidates are tried before the backend:

1. **The reference** ``x_ref`` (``"reference"``): a point the allocator knows zeroes
   every task and meets every equality (``qp_wbc``'s consistent reference). If it also
   meets every inequality and bound, and the objective's gradient vanishes there
   (``H x_ref + g = 0``: no equality needs a multiplier), it is the optimum: the KKT
   conditions hold with all multipliers zero.
2. **The equality-constrained optimum** (``"equality"``): one symmetric KKT solve with the
   equalities, the bounds whose two sides coincide (a swing foot's forces are fixed at
   zero) eliminated, and the other inequalities ignored::

       [H_ff  A_f^T] [x_f]   [-g_f - H_fc x_c]
       [A_f   0    ] [ y ] = [ b - A_c x_c   ]

   (f: free entries, c: fixed ones; rows of A that are identically zero, as a swing foot's
   motion rows ``0 = 0``, dropped). If the solution meets every inequality and bound it is
   the optimum of the whole QP: the multipliers of the ignored constraints are zero.
3. Otherwise (``"qp"``) the backend solves the QP.

Both checks use :data:`EXACT_TOL`: a candidate is accepted only if it violates no
constraint by more than that, so an accepted shortcut is exact to rounding. The
allocator records the path of every tick (``info["path"]``; counts in ``metrics.json``).
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np

from robots.linalg import lapack
from wbc.qp.problem import DenseQP
from wbc.qp.solvers import SolveResult

EXACT_TOL = 1e-9
"""Largest constraint violation of an accepted shortcut [unit of the constraint]."""
STATIONARY_TOL = 1e-9
"""Largest |H x + g| entry, relative to 1 + max |g|, at an accepted reference."""
PATHS = ("reference", "equality", "qp")
"""The paths a tick can take, in the order they are tried."""
SHORTCUT_PATHS = PATHS[:2]
"""The paths that solve no QP; a result with one of these statuses took that path."""


def path_of(result: SolveResult) -> str:
    """The path a tick's ``result`` took: its status for a shortcut, else ``"qp"``."""
    return result.status if result.status in SHORTCUT_PATHS else "qp"


def reference_optimum(qp: DenseQP, x_ref: np.ndarray) -> bool:
    """True when ``x_ref`` is the optimum of ``qp`` (path 1 of the module docstring)."""
    if not math.isfinite(np.add.reduce(x_ref)):
        return False
    gradient = qp.H.dot(x_ref)
    gradient += qp.g
    scale = 1.0 + float(np.max(np.abs(qp.g))) if qp.n else 1.0
    if float(np.max(np.abs(gradient))) > STATIONARY_TOL * scale:
        return False
    return qp.max_violation(x_ref) <= EXACT_TOL


def equality_optimum(qp: DenseQP) -> np.ndarray | None:
    """The equality-constrained optimum of ``qp`` (fixed bounds eliminated), or None when
    its KKT matrix is singular (path 2 of the module docstring; feasibility not checked).

    One LAPACK ``dsysv`` (Bunch-Kaufman) on the symmetric KKT matrix, the routine
    ``scipy.linalg.solve(..., assume_a="sym")`` calls, without its Python-side checks."""
    n = qp.n
    fixed = qp.lb == qp.ub
    x = np.zeros(n)
    if fixed.any():
        free = ~fixed
        x[fixed] = qp.lb[fixed]
        free_index = np.flatnonzero(free)
        h_free = qp.H[free_index]
        h_ff = h_free[:, free_index]
        rhs_x = -qp.g[free_index] - h_free.dot(x)
        a_f = qp.A[:, free_index]
        rhs_y = qp.b - qp.A.dot(x)
    else:
        free_index = slice(None)
        h_ff, rhs_x, a_f, rhs_y = qp.H, -qp.g, qp.A, qp.b
    keep = np.logical_or.reduce(a_f != 0.0, axis=1) if a_f.shape[0] else np.zeros(0, bool)
    if not keep.all():
        if np.any(rhs_y[~keep] != 0.0):
            return None  # 0 = b with b != 0: no equality-feasible point
        a_f, rhs_y = a_f[keep], rhs_y[keep]
    m, nf = a_f.shape[0], h_ff.shape[0]
    if nf == 0:  # every entry fixed: the bounds decide (A x = b is checked by the caller)
        return x if math.isfinite(np.add.reduce(x)) else None
    kkt = np.zeros((nf + m, nf + m), order="F")
    kkt[:nf, :nf] = h_ff
    kkt[:nf, nf:] = a_f.T  # dsysv reads the upper triangle
    rhs = np.concatenate((rhs_x, rhs_y))
    _, _, solution, info = lapack().dsysv(kkt, rhs, lwork=_sysv_lwork(nf + m),
                                          overwrite_a=True, overwrite_b=True)
    if info != 0:
        return None  # singular (info > 0) or a bad argument
    x[free_index] = solution[:nf]
    return x if math.isfinite(np.add.reduce(x)) else None


@functools.cache
def _sysv_lwork(size: int) -> int:
    work, info = lapack().dsysv_lwork(size)
    return max(int(work), 1) if info == 0 else max(size, 1)


def solve_with_shortcuts(qp: DenseQP, x_ref: np.ndarray | None) -> SolveResult | None:
    """The optimum by path 1 or 2 as a :class:`~wbc.qp.solvers.SolveResult` (status
    ``"reference"`` or ``"equality"``, 0 iterations), or None when the backend must solve."""
    start = time.perf_counter()
    if x_ref is not None and reference_optimum(qp, x_ref):
        return SolveResult(x_ref.copy(), True, "reference", 0, time.perf_counter() - start,
                           qp.objective(x_ref))
    x = equality_optimum(qp)
    if x is not None and qp.max_violation(x) <= EXACT_TOL:
        return SolveResult(x, True, "equality", 0, time.perf_counter() - start,
                           qp.objective(x))
    return None

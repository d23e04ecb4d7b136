"""The first exact shortcut of ``qp_wbc`` decided before the QP is assembled.

``qp_wbc``'s consistent reference x_ref = (a_ref, f_ref) is built so that every built-in
task's residual is zero or nearly so (:mod:`wbc.wholebody.allocator`):

* the trunk, posture, effort and force-regularization targets are x_ref's own entries (or
  tau(x_ref), computed by the same map): their residuals vanish identically;
* the tool and swing-foot residuals, and the stance feet's motion equalities, are the rows
  of the weighted projection that defines a_ref: they vanish to rounding;
* the free flyer's dynamics rows vanish when f_ref is the least-norm split of the
  trunk's wrench and the stance can carry it (not with a planned f_ref).

So x_ref is the optimum of the QP (every task at its minimum, zero, and every constraint
met: the KKT conditions with all multipliers zero) exactly when those residuals vanish
and x_ref meets every inequality and bound. :func:`reference_optimal_objective` decides
that from the tick's arrays, without the QP's H, g or constraint matrices, with the tolerances of
:mod:`wbc.qp.shortcuts`: the stationarity test |H x_ref + g| <= STATIONARY_TOL (1 + |g|)
becomes |sum_i A_i^T W_i r_i| <= STATIONARY_TOL / 2 over the projection's rows (without
the scale term, which only loosens it), and no violation may exceed EXACT_TOL. It applies
to the built-in tasks only; with a task of the user's the allocator assembles the QP and
checks there.
"""

from __future__ import annotations

import numpy as np

from wbc.qp.shortcuts import EXACT_TOL, STATIONARY_TOL

_max = np.maximum.reduce


def reference_optimal_objective(
        rows: np.ndarray, rhs: np.ndarray, weights: np.ndarray, a_ref: np.ndarray,
        f_ref: np.ndarray, tau_ref: np.ndarray, dynamics_residual: np.ndarray,
        effort_limit: np.ndarray, force_bounds: tuple[np.ndarray, np.ndarray],
        stance_cone: np.ndarray,
        joint_bounds: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> float | None:
    """The objective at x_ref = (a_ref, f_ref) when it is the optimum, else None.

    Args:
        rows, rhs: the projection's rows A (m, nv) and what A a must equal (m,).
        weights: each row's weight in the QP's objective (m,) [-]; 0 marks an equality
            row (a stance foot's motion), checked as a violation instead.
        a_ref: (nv,) [m/s^2, rad/s^2]. f_ref: the stacked forces (nf,) [N, N m].
        tau_ref: tau(x_ref) (na,) [N m]. effort_limit: |tau| (na,) [N m] (inf: unlimited).
        dynamics_residual: the unactuated rows of M a_ref + h - J_c^T f_ref [N, N m].
        force_bounds: (lower, upper) of the stacked forces this stance (nf,) (swing: 0).
        stance_cone: the stance contacts' cone rows on the stacked forces (rows, nf).
        joint_bounds: (indices into a, lower, upper) of the joint-limit bounds, or None.
    """
    if not np.isfinite(a_ref.sum() + f_ref.sum() + tau_ref.sum() + dynamics_residual.sum()):
        return None  # (NaN fails no comparison below: it must fail here)
    worst = max(_max(np.abs(dynamics_residual), initial=0.0),
                _max(np.abs(tau_ref) - effort_limit, initial=0.0))
    if worst > EXACT_TOL:  # the cheapest tests first (a planned f_ref fails here)
        return None
    residual = rows.dot(a_ref)
    residual -= rhs
    weighted = weights * residual
    if _max(np.abs(rows.T.dot(weighted))) > 0.5 * STATIONARY_TOL:
        return None
    worst = max(worst, _max(np.abs(residual[weights == 0.0]), initial=0.0))
    if f_ref.shape[0]:
        lower, upper = force_bounds
        worst = max(worst, _max(np.maximum(lower - f_ref, f_ref - upper)),
                    _max(stance_cone.dot(f_ref), initial=0.0))
    if joint_bounds is not None:
        indices, a_lower, a_upper = joint_bounds
        a = a_ref[indices]
        worst = max(worst, _max(np.maximum(a_lower - a, a - a_upper), initial=0.0))
    if worst > EXACT_TOL:
        return None
    return float(weighted.dot(residual))

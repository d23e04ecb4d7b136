"""Low-pass filter D(s) choices and the L1 control-law realization.

The L1 control law (design.md section 2, paper eqs. 13-14) is

    u(s) = -K D(s) eta(s),   eta = omega0 u_applied + sigma1 + eta2m - drive,
    eta2m(s) = H_m(s)^-1 H_um(s) sigma2(s),

with H_m = C (sI - A_m)^-1 B_m and H_um = C (sI - A_m)^-1 B_um. Writing
u_applied = u + delta (delta = what saturation removed) and solving the omega0 u loop
algebraically gives one proper linear system from (sigma1, sigma2, drive, delta) to u:

    u = G(s) (sigma1 + H_m^-1 H_um sigma2 - drive + omega0 delta),
    G(s) = -(I + K D omega0)^-1 K D.

H_m^-1 H_um is improper in general (for the paper's A_m it is m_hat (s + 1.4) per axis);
only the product G H_m^-1 H_um has to be proper, which is what :func:`l1_control_law`
checks. D(s) is scalar (the same filter on every input channel); K and omega0 may be
full matrices.
"""

from __future__ import annotations

import control
import numpy as np

from l1.errors import L1DesignError

_TOL = 1e-9


def integrator_filter() -> control.TransferFunction:
    """The paper's D(s) = 1/s: with K, C(s) = K / (s + K) per channel."""
    return control.tf([1.0], [1.0, 0.0])


def second_order_filter(bandwidth: float) -> control.TransferFunction:
    """D(s) = w_f / (s (s + w_f)), relative degree 2 [w_f in rad/s].

    It makes C(s) H_m^-1 H_um strictly proper, so position-estimate noise no longer
    reaches the force command through a direct feedthrough.
    """
    if not bandwidth > 0.0:
        raise L1DesignError("filter_bandwidth", bandwidth, "must be positive (rad/s)")
    return control.tf([bandwidth], [1.0, bandwidth, 0.0])


def as_siso_state_space(d: control.TransferFunction | control.StateSpace) -> control.StateSpace:
    """D(s) as a SISO state-space system; it must be strictly proper."""
    sys = control.ss(d)
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise L1DesignError("filter", d, "D(s) must be single-input single-output")
    if np.any(np.abs(sys.D) > _TOL):
        raise L1DesignError("filter", d, "D(s) must be strictly proper")
    return sys


def filter_loop(
    d: control.TransferFunction | control.StateSpace, k: np.ndarray, omega0: np.ndarray
) -> control.StateSpace:
    """G(s) = -(I + K D omega0)^-1 K D as a state-space system (m inputs, m outputs)."""
    dss = as_siso_state_space(d)
    m = k.shape[0]
    a_d = np.kron(np.eye(m), dss.A)
    b_d = np.kron(np.eye(m), dss.B)
    c_d = np.kron(np.eye(m), dss.C)
    # x' = A_d x + B_d (omega0 u + w), u = -K C_d x
    a = a_d - b_d @ omega0 @ k @ c_d
    return control.ss(a, b_d, -k @ c_d, np.zeros((m, m)))


def _entries(sys: control.StateSpace | control.TransferFunction) -> list[list]:
    """Minimal SISO transfer functions of every entry of a MIMO system."""
    out = []
    for i in range(sys.noutputs):
        row = []
        for j in range(sys.ninputs):
            if isinstance(sys, control.StateSpace):
                entry = control.ss2tf(sys[i, j])
            else:
                entry = control.tf(sys.num[i][j], sys.den[i][j])
            row.append(_clean(entry))
        out.append(row)
    return out


def _clean(tf: control.TransferFunction) -> control.TransferFunction:
    """Cancel common poles and zeros and drop negligible coefficients."""
    num = np.atleast_1d(np.squeeze(tf.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(tf.den[0][0])).astype(float)
    scale = np.max(np.abs(den))
    num = np.where(np.abs(num) < _TOL * max(scale, np.max(np.abs(num), initial=0.0)), 0.0, num)
    if not np.any(num):
        return control.tf([0.0], [1.0])
    out = control.tf(np.trim_zeros(num, "f"), np.trim_zeros(den, "f")).minreal(tol=1e-7)
    lead = out.den[0][0][0]
    return control.tf(np.asarray(out.num[0][0]) / lead, np.asarray(out.den[0][0]) / lead)


def _is_zero(tf: control.TransferFunction) -> bool:
    return not np.any(np.abs(tf.num[0][0]) > 0.0)


def _solve(lhs: list[list], rhs: list[list]) -> list[list]:
    """Solve lhs(s) X(s) = rhs(s) over SISO rational functions (Gauss-Jordan)."""
    n = len(lhs)
    a = [row[:] + rhs_row[:] for row, rhs_row in zip(lhs, rhs, strict=True)]
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: _magnitude(a[r][col]))
        if _is_zero(a[pivot][col]):
            raise L1DesignError("c", "C (sI - A_m)^-1 B_m", "H_m(s) is singular: not invertible")
        a[col], a[pivot] = a[pivot], a[col]
        p = a[col][col]
        a[col] = [_clean(x / p) for x in a[col]]
        for r in range(n):
            if r != col and not _is_zero(a[r][col]):
                f = a[r][col]
                a[r] = [_clean(x - f * y) for x, y in zip(a[r], a[col], strict=True)]
    return [row[n:] for row in a]


def _magnitude(tf: control.TransferFunction) -> float:
    return float(np.max(np.abs(tf.num[0][0]))) if not _is_zero(tf) else 0.0


def _matmul(a: list[list], b: list[list]) -> list[list]:
    rows, inner, cols = len(a), len(b), len(b[0])
    out = []
    for i in range(rows):
        row = []
        for j in range(cols):
            acc = control.tf([0.0], [1.0])
            for k in range(inner):
                if not (_is_zero(a[i][k]) or _is_zero(b[k][j])):
                    acc = _clean(acc + a[i][k] * b[k][j])
            row.append(acc)
        out.append(row)
    return out


def unmatched_to_matched(
    a_m: np.ndarray, b_m: np.ndarray, b_um: np.ndarray, c: np.ndarray
) -> list[list[control.TransferFunction]]:
    """Entries of H_m(s)^-1 H_um(s) (m x (n-m)), possibly improper."""
    zeros_m = np.zeros((c.shape[0], b_m.shape[1]))
    zeros_um = np.zeros((c.shape[0], b_um.shape[1]))
    h_m = _entries(control.ss(a_m, b_m, c, zeros_m))
    h_um = _entries(control.ss(a_m, b_um, c, zeros_um))
    return _solve(h_m, h_um)


def l1_control_law(
    a_m: np.ndarray,
    b_m: np.ndarray,
    b_um: np.ndarray,
    c: np.ndarray,
    k: np.ndarray,
    d: control.TransferFunction | control.StateSpace,
    omega0: np.ndarray,
    use_eta2m: bool = True,
) -> control.StateSpace:
    """The whole L1 filter as one proper continuous-time state-space system.

    Inputs, in order: sigma1 (m), sigma2 (n - m), drive (m), delta (m); output: u (m).
    ``delta = u_applied - u`` lets saturation reach the filter (no wind-up). With
    ``use_eta2m = False`` the sigma2 columns are zero (eta2m dropped).
    """
    m = b_m.shape[1]
    n_um = b_um.shape[1]
    g = filter_loop(d, k, omega0)
    b_shared = np.hstack([g.B, -g.B, g.B @ omega0])  # sigma1, drive, delta
    if use_eta2m and n_um > 0:
        g_p = _matmul(_entries(g), unmatched_to_matched(a_m, b_m, b_um, c))
        for i, row in enumerate(g_p):
            for j, entry in enumerate(row):
                if len(entry.num[0][0]) > len(entry.den[0][0]):
                    raise L1DesignError(
                        "filter", f"K D(s) H_m^-1 H_um entry ({i}, {j}) = {entry}",
                        "is improper: use a D(s) of higher relative degree or set eta2m = false",
                    )
        nums = [[list(e.num[0][0]) for e in row] for row in g_p]
        dens = [[list(e.den[0][0]) for e in row] for row in g_p]
        gp_ss = control.ss(control.tf(nums, dens))
    else:
        gp_ss = control.ss(np.zeros((0, 0)), np.zeros((0, n_um)), np.zeros((m, 0)),
                           np.zeros((m, n_um)))
    ng, npp = g.nstates, gp_ss.nstates
    a = np.block([[g.A, np.zeros((ng, npp))], [np.zeros((npp, ng)), gp_ss.A]])
    b = np.block([
        [b_shared[:, :m], np.zeros((ng, n_um)), b_shared[:, m:]],
        [np.zeros((npp, m)), gp_ss.B, np.zeros((npp, 2 * m))],
    ])
    cmat = np.hstack([g.C, gp_ss.C])
    dmat = np.hstack([np.zeros((m, m)), gp_ss.D, np.zeros((m, 2 * m))])
    law = control.ss(a, b, cmat, dmat)
    if law.nstates > 0:
        law = control.minreal(law, tol=1e-9, verbose=False)
    return law

"""Low-pass filter D(s) choices and the L1 control-law realization.

The L1 control law (docs/architecture.md, "The L1 law and its discretization";
paper eqs. 13-14) is

    u(s) = -K D(s) eta(s),   eta = omega0 u + sigma1 + eta2m - drive,
    eta2m(s) = H_m(s)^-1 H_um(s) sigma2(s),

with H_m = C (sI - A_m)^-1 B_m and H_um = C (sI - A_m)^-1 B_um. Solving the omega0 u
loop algebraically gives one proper linear system from (sigma1, sigma2, drive) to u:

    u = G(s) (sigma1 + H_m^-1 H_um sigma2 - drive),   G(s) = -(I + K D omega0)^-1 K D.

G is a stable low-pass (C(s) = -G is the L1 filter), so u stays bounded when an
actuator saturates; the saturation reaches the law through the predictor, which is fed
the applied input (see :mod:`l1.controller`). Feeding the applied input into the
omega0 u loop instead would integrate the saturation deficit (wind-up) for D = 1/s.

H_m^-1 H_um is improper in general (for the paper's A_m it is m_hat (s + 1.4) per axis);
only the product G H_m^-1 H_um has to be proper, which is what :func:`l1_control_law`
checks. D(s) is scalar (the same filter on every input channel); K and omega0 may be
full matrices.
"""

from __future__ import annotations

import numpy as np

from l1._lazy import control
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
    """Cancel common poles and zeros; normalize to a monic denominator.

    A numerator that is negligible against the denominator (round-off of an exact
    zero) becomes 0; leading numerator coefficients that are round-off are trimmed.
    """
    num = np.atleast_1d(np.squeeze(tf.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(tf.den[0][0])).astype(float)
    if np.max(np.abs(num), initial=0.0) <= 1e-14 * np.max(np.abs(den)):
        return control.tf([0.0], [1.0])
    lead = np.argmax(np.abs(num) > 1e-13 * np.max(np.abs(num)))
    out = control.tf(num[lead:], np.trim_zeros(den, "f")).minreal(tol=1e-7)
    lead_den = out.den[0][0][0]
    return control.tf(np.asarray(out.num[0][0]) / lead_den,
                      np.asarray(out.den[0][0]) / lead_den)


def _is_zero(tf: control.TransferFunction) -> bool:
    return not np.any(np.abs(tf.num[0][0]) > 0.0)


def _poly_from_values(fn, degree: int, radius: float) -> np.ndarray:
    """Coefficients (highest first) of the polynomial p of degree <= ``degree`` with
    p(s) = fn(s), by interpolation at points on a circle of ``radius`` (one FFT)."""
    count = degree + 1
    phase = np.exp(1j * np.pi / count)  # half-step rotation keeps points off the real axis
    points = radius * phase * np.exp(2j * np.pi * np.arange(count) / count)
    values = np.array([fn(p) for p in points])
    scaled = np.fft.fft(values) / count  # c_k (radius * phase)^k
    coeffs = (scaled / (radius * phase) ** np.arange(count)).real
    size = np.abs(scaled)
    coeffs[size < 1e-10 * size.max()] = 0.0
    return np.trim_zeros(coeffs[::-1], "f") if np.any(coeffs) else np.zeros(1)


def _polynomial_matrix(a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """s -> C adj(sI - A) B = det(sI - A) C (sI - A)^-1 B (a polynomial matrix)."""
    n = a.shape[0]

    def value(s: complex) -> np.ndarray:
        shifted = s * np.eye(n) - a
        return np.linalg.det(shifted) * (c @ np.linalg.solve(shifted, b))

    return value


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
    """Entries of H_m(s)^-1 H_um(s) (m x (n-m)), possibly improper.

    With N(s) = C adj(sI - A_m) B, H_m^-1 H_um = N_m^-1 N_um, so by Cramer's rule entry
    (i, j) is det(N_m with column i replaced by N_um[:, j]) / det(N_m): ratios of
    polynomials of degree <= m (n - 1), found by interpolation, then reduced.
    """
    n, m = b_m.shape
    n_m = _polynomial_matrix(a_m, b_m, c)
    n_um = _polynomial_matrix(a_m, b_um, c)
    degree = m * (n - 1)
    radius = 1.5 * max(1.0, float(np.max(np.abs(np.linalg.eigvals(a_m)))))
    den = _poly_from_values(lambda s: np.linalg.det(n_m(s)), degree, radius)
    if not np.any(den):
        raise L1DesignError("c", c.tolist(), "H_m(s) = C (sI - A_m)^-1 B_m is singular")
    out = []
    for i in range(m):
        row = []
        for j in range(b_um.shape[1]):
            def replaced(s: complex, i: int = i, j: int = j) -> complex:
                mat = n_m(s).copy()
                mat[:, i] = n_um(s)[:, j]
                return np.linalg.det(mat)

            num = _poly_from_values(replaced, degree, radius)
            row.append(_clean(control.tf(num, den)))
        out.append(row)
    return out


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

    Inputs, in order: sigma1 (m), sigma2 (n - m), drive (m); output: u (m). With
    ``use_eta2m = False`` the sigma2 columns are zero (eta2m dropped).
    """
    m = b_m.shape[1]
    n_um = b_um.shape[1]
    g = filter_loop(d, k, omega0)
    b_shared = np.hstack([g.B, -g.B])  # sigma1, drive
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
        [np.zeros((npp, m)), gp_ss.B, np.zeros((npp, m))],
    ])
    cmat = np.hstack([g.C, gp_ss.C])
    dmat = np.hstack([np.zeros((m, m)), gp_ss.D, np.zeros((m, m))])
    law = control.ss(a, b, cmat, dmat)
    if law.nstates > 0:
        law = control.minreal(law, tol=1e-9, verbose=False)
    return law

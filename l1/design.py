"""An L1 adaptive controller design: the matrices, the filter, the sampling periods.

Notation follows docs/architecture.md ("The L1 law and its discretization") and the
paper (eqs. 8-20):

    plant:      X' = A_m X + B_m (omega u + f1) + B_um f2,     y = C X
    predictor:  Xhat' = A_m Xhat + B_m (omega0 u + sigma1) + B_um sigma2
    adaptation: [sigma1; sigma2] = -B^-1 Phi(T_s)^-1 exp(A_m T_s) (Xhat - X)  every T_s
    control:    u = -K D(s) (omega0 u + sigma1 + eta2m - drive)

The design is general in n states and m inputs. Everything derived from it (the exact
discretizations, the adaptation gain, the filter realization) is computed once here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TypedDict, Unpack

import numpy as np

from l1._lazy import control
from l1.errors import L1DesignError
from l1.filters import integrator_filter, l1_control_law


def _zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization (A_d, B_d) by one block exponential."""
    import scipy.linalg  # loaded when a design is first discretized, not at CLI start

    n, p = b.shape
    block = np.zeros((n + p, n + p))
    block[:n, :n] = a
    block[:n, n:] = b
    e = scipy.linalg.expm(block * dt)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True)
class L1Design:
    """Parameters of an L1 adaptive controller with piecewise-constant adaptation.

    Attributes:
        a_m: desired (predictor) dynamics, Hurwitz, (n, n).
        b_m: matched input matrix, (n, m). For a Cartesian force input on a point
            mass m_hat its nonzero entries are 1 / m_hat [1/kg].
        b_um: unmatched input matrix, (n, n - m); B = [b_m, b_um] must be invertible.
        c: output matrix, (m, n).
        k: feedback gain of the filter, (m, m) [1/s for D(s) = 1/s].
        d: strictly proper SISO D(s), applied to every input channel.
        omega0: nominal input gain (best guess of omega), (m, m).
        adaptation_period: T_s of the piecewise-constant adaptation law [s].
        control_period: period at which the predictor and filter run [s]; T_s must be
            an integer multiple of it.
        use_eta2m: include eta2m = H_m^-1 H_um sigma2 in the control law.
    """

    a_m: np.ndarray
    b_m: np.ndarray
    b_um: np.ndarray
    c: np.ndarray
    k: np.ndarray
    d: control.TransferFunction | control.StateSpace = field(default_factory=integrator_filter)
    omega0: np.ndarray | None = None
    adaptation_period: float = 0.01
    control_period: float = 0.001
    use_eta2m: bool = True

    def __post_init__(self) -> None:
        for name in ("a_m", "b_m", "b_um", "c", "k"):
            object.__setattr__(self, name, np.atleast_2d(np.asarray(getattr(self, name), float)))
        n, m = self.b_m.shape
        if self.omega0 is None:
            object.__setattr__(self, "omega0", np.eye(m))
        object.__setattr__(self, "omega0", np.atleast_2d(np.asarray(self.omega0, float)))
        shapes = {"a_m": (n, n), "b_um": (n, n - m), "c": (m, n), "k": (m, m), "omega0": (m, m)}
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise L1DesignError(name, getattr(self, name).tolist(),
                                    f"must have shape {shape} for n = {n}, m = {m}")
        if np.any(np.linalg.eigvals(self.a_m).real >= 0.0):
            raise L1DesignError("a_m", self.a_m.tolist(), "must be Hurwitz (all eigenvalues in "
                                f"the open left half-plane; got {np.linalg.eigvals(self.a_m)})")
        if abs(np.linalg.det(np.hstack([self.b_m, self.b_um]))) < 1e-12:
            raise L1DesignError("b_um", self.b_um.tolist(), "B = [B_m, B_um] must be invertible")
        if not self.control_period > 0.0:
            raise L1DesignError("control_period", self.control_period, "must be positive")
        if not self.adaptation_period > 0.0:
            raise L1DesignError("adaptation_period", self.adaptation_period, "must be positive")
        ratio = self.adaptation_period / self.control_period
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise L1DesignError("adaptation_period", self.adaptation_period,
                                f"must be a multiple of control_period = {self.control_period}")

    # --- sizes ------------------------------------------------------------------------

    @property
    def n(self) -> int:
        """Number of states."""
        return self.b_m.shape[0]

    @property
    def m(self) -> int:
        """Number of (matched) inputs."""
        return self.b_m.shape[1]

    @property
    def steps_per_adaptation(self) -> int:
        """Control steps per adaptation period T_s / dt."""
        return round(self.adaptation_period / self.control_period)

    # --- derived quantities ----------------------------------------------------------

    @cached_property
    def b(self) -> np.ndarray:
        """B = [B_m, B_um], (n, n)."""
        return np.hstack([self.b_m, self.b_um])

    @cached_property
    def phi(self) -> np.ndarray:
        """Phi(T_s) = A_m^-1 (exp(A_m T_s) - I), from expm([[A_m, I], [0, 0]] T_s)."""
        return _zoh(self.a_m, np.eye(self.n), self.adaptation_period)[1]

    @cached_property
    def adaptation_gain(self) -> np.ndarray:
        """Gamma with [sigma1; sigma2] = Gamma (Xhat - X): -B^-1 Phi^-1 exp(A_m T_s)."""
        import scipy.linalg

        e = scipy.linalg.expm(self.a_m * self.adaptation_period)
        return -np.linalg.solve(self.b, np.linalg.solve(self.phi, e))

    @cached_property
    def k_g(self) -> np.ndarray:
        """Static feedforward K_g = -(C A_m^-1 B_m)^-1 (paper eq. 20)."""
        dc = self.c @ np.linalg.solve(self.a_m, self.b_m)
        if abs(np.linalg.det(dc)) < 1e-12:
            raise L1DesignError("c", self.c.tolist(), "C A_m^-1 B_m is singular: K_g undefined")
        return -np.linalg.inv(dc)

    @cached_property
    def predictor_discrete(self) -> tuple[np.ndarray, np.ndarray]:
        """(A_d, B_d) of the predictor at the control rate, inputs [omega0 u + sigma1; sigma2]."""
        return _zoh(self.a_m, self.b, self.control_period)

    @cached_property
    def control_law(self) -> control.StateSpace:
        """Continuous filter from (sigma1, sigma2, drive) to u; see l1.filters."""
        return l1_control_law(self.a_m, self.b_m, self.b_um, self.c, self.k, self.d,
                              self.omega0, self.use_eta2m)

    @cached_property
    def control_law_discrete(self) -> control.StateSpace:
        """The filter discretized exactly (zero-order hold) at the control period."""
        law = self.control_law
        if law.nstates == 0:
            return control.ss([], [], [], law.D, self.control_period)
        return control.c2d(law, self.control_period, method="zoh")


class DesignOverrides(TypedDict, total=False):
    """The :class:`L1Design` fields :func:`cartesian_design` passes on (see there)."""

    a_m: np.ndarray
    b_m: np.ndarray
    b_um: np.ndarray
    c: np.ndarray
    d: control.TransferFunction | control.StateSpace
    omega0: np.ndarray | None
    adaptation_period: float
    control_period: float
    use_eta2m: bool


class PaperDesignOverrides(DesignOverrides, total=False):
    """What :func:`paper_design` accepts: :class:`DesignOverrides` and the two structure
    parameters of :func:`cartesian_design`."""

    a_m_block: np.ndarray | None
    k: float | np.ndarray


def cartesian_design(expected_mass: float | Sequence[float] = 5.0, axes: int = 2,
                     a_m_block: np.ndarray | None = None, k: float | np.ndarray = 50.0,
                     **overrides: Unpack[DesignOverrides]) -> L1Design:
    """The paper's structure (eqs. 27-31) on ``axes`` Cartesian axes of a point mass.

    Per axis i, the state is (p_i, pdot_i) and the input the force on that axis [N]:
    A_m = blockdiag(A1, ..., A1) with A1 = ``a_m_block`` (default [[0, 1], [-1, -1.4]]);
    B_m = 1/m_hat on the velocity rows; B_um = the position rows (e1, e3, ...);
    C selects the positions; K = k I [1/s] (or the matrix ``k``). ``overrides`` go to
    :class:`L1Design` (d, adaptation_period, control_period, use_eta2m, ...).

    ``expected_mass`` may give one value per axis: a rotational axis then has its inertia
    [kg m^2], its state (angle, rate) [rad, rad/s] and a torque input [N m] (the trunk
    task of a legged robot: height, roll, pitch).
    """
    masses = np.broadcast_to(np.asarray(expected_mass, float), (max(axes, 1),))
    if axes < 1:
        raise L1DesignError("axes", axes, "must be at least 1")
    if not (masses > 0.0).all():
        raise L1DesignError("expected_mass", expected_mass, "must be positive (kg)")
    a1 = np.array([[0.0, 1.0], [-1.0, -1.4]]) if a_m_block is None else np.asarray(
        a_m_block, float)
    n = 2 * axes
    b_m = np.zeros((n, axes))
    b_um = np.zeros((n, axes))
    c = np.zeros((axes, n))
    for i in range(axes):
        b_m[2 * i + 1, i] = 1.0 / masses[i]
        b_um[2 * i, i] = 1.0
        c[i, 2 * i] = 1.0
    gain = k * np.eye(axes) if np.ndim(k) == 0 else np.asarray(k, float)
    params = dict(a_m=np.kron(np.eye(axes), a1), b_m=b_m, b_um=b_um, c=c, k=gain)
    params.update(overrides)
    return L1Design(**params)


def paper_design(expected_mass: float = 5.0,
                 **overrides: Unpack[PaperDesignOverrides]) -> L1Design:
    """The paper's constants (eqs. 27-31) for an expected object mass [kg].

    A_m = blockdiag(A1, A1), A1 = [[0, 1], [-1, -1.4]]; B_m = 1/m_hat on the velocity
    rows; B_um = [e1, e3]; C selects (x_e, z_e); K = 50 I; D(s) = 1/s; T_s = 10 ms.
    """
    return cartesian_design(expected_mass, axes=2, **overrides)

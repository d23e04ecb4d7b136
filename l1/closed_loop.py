"""Eigenvalues of the linearized, sampled closed loop and the input time-delay margin.

The closed loop is the linearized plant (:class:`robots.linearize.LinearPlant`,
discretized exactly with a zero-order hold at the control period dt) with the
controller exactly as ``l1.controller`` and ``wbc.task_space`` run it, step k:

1. X_k = C x_k; on adaptation steps (k mod N = 0, N = T_s / dt)
   sigma = Gamma (Xhat_k - X_k), otherwise sigma is held;
2. drive_k = -K_PD dX_k for drives ``"pd"`` and ``"pd+kg"``, 0 for ``"kg"``;
3. u_k = C_f xf_k + D_f [sigma; drive_k];
4. xf_{k+1} = A_f xf_k + B_f [sigma; drive_k],
   Xhat_{k+1} = A_d Xhat_k + B_d [omega0 u_k + sigma1; sigma2]  (the commanded u_k);
5. the plant receives its input ``delay`` steps late.

Everything is in deviations about the rest point: the reference r is constant, so
K_g r, r_PD and the equilibrium force u* drop out, and ``"pd"`` and ``"pd+kg"`` have
the same deviation dynamics (they differ only in which equilibrium they settle at).
The PD controller alone is F = K_PD (r_PD - X), i.e. du_k = -K_PD dX_k.

Over one adaptation period the loop is periodic; its monodromy matrix
Psi = S_hold^(N-1) S_adapt decides stability (spectral radius < 1). For the PD alone
the period is one control step.

Delay placement (``delay_on``): ``"effort"`` (default) delays the joint efforts
tau = J(q)^T u computed from the measured configuration, which is what an actuator delay
does; ``"force"`` delays the task force and maps it with the current J(q). Either way the
controller's predictor sees the commanded u (it does not know about the delay).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from l1.design import L1Design, _zoh
from l1.errors import L1DesignError
from robots.linearize import LinearPlant

DELAY_PLACES = ("effort", "force")
DRIVES = ("kg", "pd", "pd+kg")


@dataclass(frozen=True)
class ClosedLoopResult:
    """Stability of the sampled closed loop at one input delay.

    Attributes:
        spectral_radius: largest |eigenvalue| of the monodromy matrix [-]; < 1 is stable.
        eigenvalues: eigenvalues of the monodromy matrix over one period [-].
        continuous_eigenvalues: ln(lambda) / period [1/s] for the nonzero eigenvalues,
            sorted by decreasing real part (equivalent continuous-time poles).
        period: the period of the monodromy matrix (T_s, or dt for the PD alone) [s].
        delay_steps: input delay in control steps.
    """

    spectral_radius: float
    eigenvalues: np.ndarray
    continuous_eigenvalues: np.ndarray
    period: float
    delay_steps: int

    @property
    def stable(self) -> bool:
        """Spectral radius strictly below one."""
        return self.spectral_radius < 1.0


@dataclass(frozen=True)
class DelayMargin:
    """Input time-delay margin found by scanning whole control steps.

    ``first_unstable`` is the smallest d >= 0 for which the delayed loop has spectral
    radius >= 1; ``margin = (first_unstable - 1) dt`` is then the largest delay for which
    that delay and every smaller whole-step delay are stable. If the loop is unstable
    without delay, ``margin`` is -dt (no margin); if nothing up to ``max_steps`` is
    unstable, ``first_unstable`` is None and ``margin`` = max_steps * dt is a lower bound.

    Attributes:
        margin: delay margin [s].
        first_unstable: the first unstable delay [control steps], or None.
        dt: control period [s].
        spectral_radii: spectral radius for d = 0, 1, ... (up to the first unstable one).
    """

    margin: float
    first_unstable: int | None
    dt: float
    spectral_radii: tuple[float, ...]

    @property
    def lower_bound_only(self) -> bool:
        """True when no unstable delay was found within the scanned range."""
        return self.first_unstable is None


def _blocks(sizes: list[int]) -> list[np.ndarray]:
    """Selection matrices E_i (size_i x total) of consecutive state blocks."""
    total = sum(sizes)
    out, start = [], 0
    for s in sizes:
        e = np.zeros((s, total))
        e[:, start:start + s] = np.eye(s)
        out.append(e)
        start += s
    return out


def _plant_io(plant: LinearPlant, dt: float, delay_on: str):
    """Discrete plant (A_d, B_d) and the map (W_x, W_u) from (x, u) to its input."""
    if delay_on not in DELAY_PLACES:
        raise L1DesignError("delay_on", delay_on, f"must be one of {DELAY_PLACES}")
    if delay_on == "effort":
        ad, bd = _zoh(plant.a_tau, plant.b_tau, dt)
        w_x, w_u = plant.effort_map()
    else:
        ad, bd = _zoh(plant.a, plant.b, dt)
        w_x, w_u = np.zeros((plant.k, 2 * plant.nv)), np.eye(plant.k)
    return ad, bd, w_x, w_u


def step_matrices(
    plant: LinearPlant,
    design: L1Design | None,
    k_pd: np.ndarray | None,
    drive: str | None,
    delay_steps: int = 0,
    delay_on: str = "effort",
    dt: float | None = None,
) -> list[np.ndarray]:
    """Per-step transition matrices z_{k+1} = S_k z_k over one period.

    ``design=None`` is the PD alone (one matrix, period dt, ``dt`` required). Otherwise
    the list has N = T_s / dt entries, the first being the adaptation step, and the
    state is z = [x (2nv); input buffer (delay * p, oldest first); Xhat (n); xf; sigma].
    """
    if design is not None:
        dt = design.control_period
    if dt is None or not dt > 0.0:
        raise L1DesignError("control_period", dt, "must be positive")
    if delay_steps < 0:
        raise L1DesignError("delay_steps", delay_steps, "must be >= 0")
    ad, bd, w_x, w_u = _plant_io(plant, dt, delay_on)
    nx, p = ad.shape[0], bd.shape[1]
    cm = plant.c
    if k_pd is not None:
        k_pd = np.atleast_2d(np.asarray(k_pd, float))
        if k_pd.shape != (plant.k, 2 * plant.k):
            raise L1DesignError("k_pd", k_pd.tolist(), f"must have shape {(plant.k, 2 * plant.k)}")

    if design is None:
        if k_pd is None:
            raise L1DesignError("k_pd", None, "the PD controller needs K_PD")
        sizes = [nx, delay_steps * p]
        e_x, e_buf = _blocks(sizes)
        u = -k_pd @ cm @ e_x
        return [_advance(ad, bd, w_x, w_u, e_x, e_buf, u, delay_steps, p)]

    if drive not in DRIVES:
        raise L1DesignError("drive", drive, f"must be one of {DRIVES}")
    if design.m != plant.k or design.n != 2 * plant.k:
        raise L1DesignError("design", f"n = {design.n}, m = {design.m}",
                            f"does not match the plant's {plant.k} task axes")
    if "pd" in drive and k_pd is None:
        raise L1DesignError("k_pd", None, f"drive {drive!r} needs K_PD")
    law = design.control_law_discrete
    af, bf, cf, df = (np.asarray(law.A), np.asarray(law.B), np.asarray(law.C),
                      np.asarray(law.D))
    n, m = design.n, design.m
    pa, pb = design.predictor_discrete
    gamma, omega0 = design.adaptation_gain, design.omega0
    nf = af.shape[0]
    sizes = [nx, delay_steps * p, n, nf, n]
    e_x, e_buf, e_xh, e_xf, e_sig = _blocks(sizes)
    drv = -k_pd @ cm @ e_x if "pd" in drive else np.zeros((m, sum(sizes)))

    mats = []
    for j in range(design.steps_per_adaptation):
        sig = gamma @ (e_xh - cm @ e_x) if j == 0 else e_sig
        u = (cf @ e_xf if nf else 0.0) + df[:, :n] @ sig + df[:, n:n + m] @ drv
        rows = _advance(ad, bd, w_x, w_u, e_x, e_buf, u, delay_steps, p)
        xh_next = pa @ e_xh + pb @ np.vstack([omega0 @ u + sig[:m], sig[m:]])
        rows = np.vstack([rows, xh_next])
        if nf:
            rows = np.vstack([rows, af @ e_xf + bf[:, :n] @ sig + bf[:, n:n + m] @ drv])
        mats.append(np.vstack([rows, sig]))
    return mats


def _advance(ad, bd, w_x, w_u, e_x, e_buf, u, delay, p) -> np.ndarray:
    """Rows of [x_{k+1}; buffer_{k+1}] given the command map ``u`` (rows over z)."""
    w = w_x @ e_x + w_u @ u
    if delay == 0:
        return ad @ e_x + bd @ w
    x_next = ad @ e_x + bd @ e_buf[:p]
    buf_next = np.vstack([e_buf[p:], w])
    return np.vstack([x_next, buf_next])


def monodromy(mats: list[np.ndarray]) -> np.ndarray:
    """Psi = S_{N-1} ... S_1 S_0."""
    out = mats[0]
    for s in mats[1:]:
        out = s @ out
    return out


def analyze(
    plant: LinearPlant,
    design: L1Design | None,
    k_pd: np.ndarray | None,
    drive: str | None,
    delay_steps: int = 0,
    delay_on: str = "effort",
    dt: float = 0.001,
) -> ClosedLoopResult:
    """Spectral radius and equivalent continuous poles of the sampled closed loop.

    ``dt`` is used only for the PD alone (``design=None``); an L1 design carries its own
    control period.
    """
    mats = step_matrices(plant, design, k_pd, drive, delay_steps, delay_on, dt)
    period = dt if design is None else design.adaptation_period
    eig = np.linalg.eigvals(monodromy(mats))
    nonzero = eig[np.abs(eig) > 1e-300]
    cont = np.log(nonzero.astype(complex)) / period
    cont = cont[np.argsort(-cont.real)]
    return ClosedLoopResult(float(np.max(np.abs(eig))), eig, cont, period, delay_steps)


def delay_margin(
    plant: LinearPlant,
    design: L1Design | None,
    k_pd: np.ndarray | None,
    drive: str | None,
    max_delay: float = 0.3,
    delay_on: str = "effort",
    dt: float = 0.001,
) -> DelayMargin:
    """Scan d = 0, 1, 2, ... control steps up to ``max_delay`` [s]; see :class:`DelayMargin`."""
    if design is not None:
        dt = design.control_period
    max_steps = int(round(max_delay / dt))
    radii = []
    for d in range(max_steps + 1):
        rho = analyze(plant, design, k_pd, drive, d, delay_on, dt).spectral_radius
        radii.append(rho)
        if rho >= 1.0:
            return DelayMargin((d - 1) * dt, d, dt, tuple(radii))
    return DelayMargin(max_steps * dt, None, dt, tuple(radii))

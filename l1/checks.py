"""Design checks of an L1 design (and of a Cartesian PD), reported before any simulation.

Static checks (docs/paper.md, "Design checks"; docs/architecture.md, "Conventions"):

* A_m Hurwitz; (A_m, B_m) controllable; K_g = -(C A_m^-1 B_m)^-1 finite;
* the filter loop -omega K D is stable for every omega in a range, and C(0) = I;
* the paper's criterion eq. (26), ||H_xm(s) C(s) K_PD||_L1 < 1, with
  H_xm = (sI - A_m)^-1 B_m and C(s) = omega0 K D (I + omega0 K D)^-1.

Eq. (26) is a sufficient condition only; for the paper's constants it fails by two
orders of magnitude (about 241). What decides stability about an operating point is the
spectral radius of the linearized sampled closed loop (``l1.closed_loop``), reported
together with the input time-delay margin when a linearized plant is given.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from l1 import closed_loop
from l1._lazy import control
from l1.design import L1Design
from l1.errors import L1DesignError
from l1.filters import filter_loop
from robots.linearize import LinearPlant

_EFOLDS = 32.0  # e-folds kept by the impulse-response horizon (e^-32 ~ 1e-14)
_STEPS_PER_RADIAN = 20.0  # grid points per radian of the fastest live mode


MAX_L1_NORM_STEPS = 400_000
"""Step budget of :func:`l1_norm` (about 2 s); a lightly damped fast system gets a coarser
grid instead of an unbounded run time."""


def l1_norm(sys: control.StateSpace, max_steps: int = MAX_L1_NORM_STEPS) -> float:
    """L1 norm of a stable continuous LTI system: max_i sum_j ||h_ij||_1 (+ |D_ij|).

    The impulse response h(t) = C e^{At} B is stepped exactly (matrix exponential) on a
    grid, and between grid points the integral of h is also exact (block exponential
    of [[A, 0], [C, 0]]). Only grid intervals where an entry changes sign use the
    quadratic through the end values of h with the exact integral of h there, whose
    error is O(dt^4 |d^3h/dt^3|) per sign change. The grid step is 0.05 / |lambda| of
    the fastest mode still alive (not yet decayed by e^-32), so it coarsens as fast
    modes die; the horizon is where the slowest mode has decayed by e^-32 (times
    1 + (n - 1) / 4 for the polynomial growth of repeated poles), so the neglected
    tail is below 1e-14 relative. Relative accuracy: about 1e-8 for a zeta = 0.05
    second-order system (hundreds of sign changes), 1e-10 or better for well damped
    ones (tested against closed forms); worse only near tangent zero crossings.

    When that grid would need more than ``max_steps`` steps in all (a fast, very lightly
    damped mode: many oscillations before it decays), every segment's step is coarsened
    by the same factor to fit; the sign-change error then grows as that factor^4.

    Returns inf for a system with a pole in the closed right half-plane (after
    removing uncontrollable/unobservable modes).
    """
    sys = control.ss(sys)
    if sys.isdtime(strict=True):
        raise L1DesignError("system", sys, "l1_norm needs a continuous-time system")
    a, b, c, d = (np.asarray(sys.A, float), np.asarray(sys.B, float),
                  np.asarray(sys.C, float), np.asarray(sys.D, float))
    feedthrough = np.abs(d)
    n = a.shape[0]
    if n == 0:
        return float(np.max(feedthrough.sum(axis=1)))
    eig = np.linalg.eigvals(a)
    if np.any(eig.real >= 0.0):
        red = control.minreal(sys, tol=1e-9, verbose=False)
        if red.nstates == 0:
            return float(np.max(feedthrough.sum(axis=1)))
        if np.any(np.linalg.eigvals(red.A).real >= 0.0):
            return float("inf")
        a, b, c = np.asarray(red.A), np.asarray(red.B), np.asarray(red.C)
        n, eig = a.shape[0], np.linalg.eigvals(red.A)
    decay_time = _EFOLDS / -eig.real  # when each mode has decayed by e^-32
    horizon = float(np.max(decay_time)) * (1.0 + 0.25 * (n - 1))
    q, p = c.shape[0], b.shape[1]

    total = np.zeros((q, p))
    x = b.copy()
    h = c @ x
    t = 0.0
    segments = []
    for t_end in sorted(set(np.append(decay_time[decay_time < horizon], horizon))):
        if t_end <= t:
            continue
        alive = np.abs(eig[decay_time >= min(t_end, float(np.max(decay_time)))])
        dt = 1.0 / (_STEPS_PER_RADIAN * float(np.max(alive)))
        segments.append((t, t_end, max(int(np.ceil((t_end - t) / dt)), 1)))
        t = t_end
    factor = max(1.0, sum(steps for _, _, steps in segments) / max_steps)
    for t, t_end, steps in segments:
        steps = max(int(np.ceil(steps / factor)), 1)
        dt = (t_end - t) / steps
        block = np.zeros((n + q, n + q))
        block[:n, :n] = a
        block[n:, :n] = c
        e = scipy.linalg.expm(block * dt)
        phi, psi = e[:n, :n], e[n:, :n]  # x(t+dt) = phi x(t), int_t^{t+dt} h = psi x(t)
        for _ in range(steps):
            integral = psi @ x
            x = phi @ x
            h_next = c @ x
            crossing = h * h_next < 0.0
            absolute = np.abs(integral)
            if np.any(crossing):
                absolute[crossing] = _abs_integral_crossing(
                    h[crossing], h_next[crossing], integral[crossing] / dt) * dt
            total += absolute
            h = h_next
    return float(np.max((total + feedthrough).sum(axis=1)))


def _abs_integral_crossing(h0: np.ndarray, h1: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """int_0^1 |p(u)| du for the quadratic p with p(0) = h0, p(1) = h1, int_0^1 p = mean.

    On an interval where h changes sign, p matches the end values of h and its exact
    integral, so the error is O(dt^4 |d^3h/dt^3|) per sign change. p has exactly one
    root in (0, 1).
    """
    c = 3.0 * (h0 + h1) - 6.0 * mean
    b = h1 - h0 - c
    disc = np.sqrt(np.maximum(b * b - 4.0 * c * h0, 0.0))
    q = -0.5 * (b + np.where(b >= 0.0, disc, -disc))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1, r2 = q / c, h0 / q
    root = np.where((r2 >= 0.0) & (r2 <= 1.0), r2, r1)
    root = np.clip(np.nan_to_num(root, nan=0.5), 0.0, 1.0)
    left = h0 * root + b * root**2 / 2.0 + c * root**3 / 3.0
    return np.abs(left) + np.abs(mean - left)


def filter_c(design: L1Design, omega: np.ndarray | None = None) -> control.StateSpace:
    """C(s) = omega K D (I + omega K D)^-1 in state space (omega defaults to omega0)."""
    omega = design.omega0 if omega is None else omega
    g = filter_loop(design.d, design.k, omega)  # -(I + K D omega)^-1 K D
    return control.ss(g.A, g.B, -omega @ np.asarray(g.C), -omega @ np.asarray(g.D))


def criterion_26(design: L1Design, k_pd: np.ndarray) -> float:
    """||H_xm(s) C(s) K_PD||_L1 of paper eq. (26)."""
    k_pd = np.atleast_2d(np.asarray(k_pd, float))
    if k_pd.shape != (design.m, design.n):
        raise L1DesignError("k_pd", k_pd.tolist(), f"must have shape {(design.m, design.n)}")
    h_xm = control.ss(design.a_m, design.b_m, np.eye(design.n), np.zeros((design.n, design.m)))
    gain = control.ss(np.zeros((0, 0)), np.zeros((0, design.n)), np.zeros((design.m, 0)), k_pd)
    return l1_norm(h_xm * filter_c(design) * gain)


@dataclass(frozen=True)
class CheckResult:
    """One design check: its name, verdict, the number it rests on and an explanation."""

    name: str
    passed: bool
    value: object
    detail: str


def _jsonable(value: object) -> object:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, complex | np.complexfloating):
        return [float(value.real), float(value.imag)]
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | float | np.integer | np.floating):
        return float(value)
    return value


@dataclass(frozen=True)
class DesignReport:
    """All checks of one controller configuration."""

    checks: list[CheckResult] = field(default_factory=list)
    not_applicable: dict[str, str] = field(default_factory=dict)
    """Checks that do not apply to this robot or controller, with the reason."""

    @property
    def passed(self) -> bool:
        """True when every check passed."""
        return all(c.passed for c in self.checks)

    def get(self, name: str) -> CheckResult | None:
        """The check called ``name``, or None."""
        return next((c for c in self.checks if c.name == name), None)

    def verdict(self) -> str:
        """One plain sentence on what the checks mean together."""
        eq26, loop = self.get("eq26_l1_norm"), self.get("closed_loop_eigenvalues")
        others = [c for c in self.checks if not c.passed and c.name != "eq26_l1_norm"]
        if others:
            return "FAIL: " + ", ".join(c.name for c in others) + " failed."
        if eq26 is not None and not eq26.passed:
            if loop is not None:
                return (f"eq. (26) fails ({eq26.value:.4g} >= 1), but it is only a sufficient "
                        "condition; the linearized sampled closed loop is stable (spectral "
                        f"radius {loop.value:.6f} < 1), so the design is stable about this "
                        "operating point.")
            if "closed_loop_eigenvalues" in self.not_applicable:
                return (f"eq. (26) fails ({eq26.value:.4g} >= 1); it is only a sufficient "
                        "condition, so this says nothing either way, and this robot has no "
                        "linearized closed-loop check (see its n/a line): run it and read "
                        "the steady error and the warnings l1wbc run prints.")
            return (f"eq. (26) fails ({eq26.value:.4g} >= 1); it is only a sufficient condition, "
                    "so this says nothing either way: give a plant for the closed-loop check.")
        return "PASS: all checks passed."

    def format(self) -> str:
        """Aligned plain-text table, one line per check, and the verdict."""
        rows = [(c.name, "pass" if c.passed else "FAIL", _short(c.value), c.detail)
                for c in self.checks]
        header = ("check", "result", "value", "detail")
        widths = [max(len(r[i]) for r in [header, *rows]) for i in range(3)]
        widths[0] = max([widths[0], *(len(name) for name in self.not_applicable)])
        lines = ["  ".join(x.ljust(w) for x, w in zip(r[:3], widths, strict=True)) + "  " + r[3]
                 for r in [header, *rows]]
        lines += [f"{name.ljust(widths[0])}  {'n/a'.ljust(widths[1])}  {''.ljust(widths[2])}  "
                  f"{reason}" for name, reason in self.not_applicable.items()]
        return "\n".join([*lines, "", "verdict: " + self.verdict()])

    def to_dict(self) -> dict:
        """JSON-serializable form (numbers as floats, arrays as lists)."""
        return {"passed": self.passed, "verdict": self.verdict(),
                "checks": [{"name": c.name, "passed": bool(c.passed), "value": _jsonable(c.value),
                            "detail": c.detail} for c in self.checks],
                "not_applicable": dict(self.not_applicable)}


def _short(value: object) -> str:
    if isinstance(value, float | np.floating):
        return f"{value:.6g}"
    if isinstance(value, np.ndarray) and value.size <= 4:
        return np.array2string(value, precision=4, separator=",").replace("\n", "")
    if isinstance(value, np.ndarray) and value.size:  # its range, not its shape
        shape = "x".join(str(n) for n in value.shape)
        if np.iscomplexobj(value):
            real = value.real
            return f"Re in [{real.min():.4g}, {real.max():.4g}] ({shape})"
        return f"[{value.min():.4g}, {value.max():.4g}] ({shape})"
    return str(value)


def static_checks(design: L1Design, omega_range: tuple[float, float] = (0.5, 2.0),
                  points: int = 13) -> list[CheckResult]:
    """A_m Hurwitz, controllability, the filter loop over omega, C(0) = I and K_g."""
    out = []
    eig = np.linalg.eigvals(design.a_m)
    out.append(CheckResult("a_m_hurwitz", bool(np.all(eig.real < 0.0)), eig,
                           f"max Re(eig A_m) = {np.max(eig.real):.4g} 1/s"))
    rank = int(np.linalg.matrix_rank(control.ctrb(design.a_m, design.b_m)))
    out.append(CheckResult("controllable", rank == design.n, rank,
                           f"rank ctrb(A_m, B_m) = {rank} of n = {design.n}"))
    lo, hi = omega_range
    if not 0.0 < lo <= hi:
        raise L1DesignError("omega_range", omega_range, "must satisfy 0 < low <= high")
    worst, worst_omega = -np.inf, lo
    for w in np.geomspace(lo, hi, points):
        loop = filter_loop(design.d, design.k, w * design.omega0)
        re = float(np.max(np.linalg.eigvals(loop.A).real)) if loop.nstates else -np.inf
        if re > worst:
            worst, worst_omega = re, float(w)
    out.append(CheckResult("filter_loop_stable", worst < 0.0, worst,
                           f"max Re(pole) of -omega K D loop over omega in [{lo:g}, {hi:g}] x "
                           f"omega0 ({points} points) = {worst:.4g} 1/s at {worst_omega:.3g}"))
    c0 = np.asarray(control.dcgain(filter_c(design)), float).reshape(design.m, design.m)
    err = float(np.max(np.abs(c0 - np.eye(design.m))))
    out.append(CheckResult("c0_identity", err < 1e-9, err, f"max |C(0) - I| = {err:.3g}"))
    try:
        k_g = design.k_g
        ok = bool(np.all(np.isfinite(k_g)))
        out.append(CheckResult("k_g_finite", ok, k_g, "K_g = -(C A_m^-1 B_m)^-1"))
    except L1DesignError as exc:
        out.append(CheckResult("k_g_finite", False, None, exc.reason))
    return out


def design_report(
    design: L1Design | None,
    k_pd: np.ndarray | None,
    drive: str | None,
    plant: LinearPlant | None,
    omega_range: tuple[float, float] = (0.5, 2.0),
    *,
    control_period: float = 0.001,
    max_delay: float = 0.3,
    delay_on: str = "effort",
) -> DesignReport:
    """All design checks of one controller; ``design=None`` means the Cartesian PD alone.

    Eq. (26) is evaluated when the drive contains the PD term. With a ``plant``, the
    spectral radius of the linearized sampled closed loop and the input time-delay
    margin (see :mod:`l1.closed_loop`) are added. ``control_period`` [s] is used only
    for the PD alone (an L1 design carries its own); ``max_delay`` [s] bounds the scan.
    """
    if design is None and k_pd is None:
        raise L1DesignError("k_pd", None, "the PD controller needs K_PD")
    checks = [] if design is None else static_checks(design, omega_range)
    if design is not None and drive is not None and "pd" in drive and k_pd is not None:
        value = criterion_26(design, k_pd)
        checks.append(CheckResult("eq26_l1_norm", value < 1.0, value,
                                  "||H_xm C K_PD||_L1 < 1 (sufficient condition only)"))
    if plant is not None:
        res = closed_loop.analyze(plant, design, k_pd, drive, 0, delay_on, control_period)
        dom = res.continuous_eigenvalues[0]
        checks.append(CheckResult(
            "closed_loop_eigenvalues", res.stable, res.spectral_radius,
            f"spectral radius over {res.period * 1e3:g} ms; least-damped pole "
            f"{dom.real:.4g}{dom.imag:+.4g}j 1/s"))
        dm = closed_loop.delay_margin(plant, design, k_pd, drive, max_delay, delay_on,
                                      control_period)
        if dm.first_unstable is None:
            detail = f"no instability up to {max_delay * 1e3:g} ms ({delay_on} delay)"
        else:
            detail = (f"stable up to {dm.margin * 1e3:g} ms of {delay_on} delay, unstable at "
                      f"{dm.first_unstable * dm.dt * 1e3:g} ms")
        checks.append(CheckResult("delay_margin", dm.margin >= dm.dt, dm.margin, detail))
    return DesignReport(checks)

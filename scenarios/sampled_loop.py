"""The run's own sampled closed loop, linearized numerically about its hold.

:mod:`l1.closed_loop` linearizes the paper's loop in closed form: the plant under
tau = J^T F, the L1 law written out. A robot from URDF runs other code between the task
force and the efforts (a QP allocator, the whole-body QP with its null-space posture), so
its loop is linearized here from that code itself: the map

    z_k -> z_{k+N},   z = [dq (nv, tangent at q0), v (nv), the controller's loop state
                           ([Xhat; xf] for an L1 controller, nothing for the PD),
                           the efforts queued by an actuator delay (d na)]

over one adaptation period (N = T_s / dt control steps; one step for the PD) is the run's
plant (:class:`robots.plant.Plant`, its integrator and substeps, no push), controller and
allocator stepped exactly as ``scenarios.runner`` steps them, with the reference held at
the start position. Its fixed point z* (the hold: the arm at rest where the controller's
steady force balances gravity) is found by Newton's method on Phi(z) - z; its Jacobian
Psi = dPhi/dz at z* by central differences. With no actuator or QP bound active the
allocator is a linear map of its data: the exact shortcuts solve it to rounding, and where
a tick needs ProxSuite's iterative solve it runs to :data:`QP_TOLERANCE` here (another
backend's tolerance would be what the differences measure: the check is then n/a).

The loop is stable about the hold when the spectral radius of Psi is below 1; its
least-damped pole is ln(lambda) / (N dt). The delay margin is the largest actuator
delay (whole control steps) that keeps it below 1.

A standing legged robot's plant is the contact plant with every foot held (its
``"sticking"`` solve: the contact problem's exact solution while every foot sticks inside
its cone, and a smooth map), and Psi is restricted to the states that keep the feet where
they stand (:meth:`LoopMap.on_contacts`): a foot displaced along the ground would stand
where it was put, a neutral direction of another hold (8 eigenvalues of exactly 1 on a
quadruped), not a mode of the loop. The trunk's reference is held at the start pose (no
sway). A walking robot's loop is periodic, not a hold: not covered.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from scenarios import models
from scenarios.config import Scenario
from scenarios.loop_map import DIFFERENCE_STEP, QP_TOLERANCE, LoopMap

__all__ = ["DIFFERENCE_STEP", "QP_TOLERANCE", "LoopMap", "SampledLoop", "cached_loop",
           "delay_margin", "describe", "differentiable", "hold", "linearize_loop", "refusal"]

NEWTON_ITERATIONS = 8
NEWTON_TOLERANCE = 1e-10
"""Fixed-point residual |Phi(z) - z| (inf-norm, the state's units) that ends Newton."""


@dataclass(frozen=True)
class SampledLoop:
    """The linearized sampled loop of one controller at one actuator delay.

    Attributes:
        spectral_radius: max |eig Psi| [-]; below 1 the hold is stable.
        least_damped: the continuous equivalent ln(lambda) / period of the eigenvalue of
            largest modulus [1/s] (its imaginary part / 2 pi is the oscillation [Hz]).
        period: N dt [s], the map's period.
        delay_steps: the actuator delay d [control steps].
        residual: |Phi(z*) - z*| at the hold found [state units].
        solver_ticks: differenced ticks on which an iterative QP solve ran (ProxSuite's,
            to :data:`QP_TOLERANCE`). With another backend on the first period's ticks,
            nothing is differenced (the differences would be its tolerance, not the
            loop's) and the other fields are NaN.
        effort_margin: min over joints of (limit - |tau*|) / limit at the hold [-].
        contacts: feet held by the plant (0 on a fixed base); with contacts, Psi is
            restricted to the states that keep them where they stand
            (:meth:`LoopMap.on_contacts`).
    """

    spectral_radius: float
    least_damped: complex
    period: float
    delay_steps: int
    residual: float
    solver_ticks: int
    effort_margin: float
    contacts: int = 0

    @property
    def stable(self) -> bool:
        """Whether the hold is stable (spectral radius below 1)."""
        return self.spectral_radius < 1.0

    @property
    def hold_found(self) -> bool:
        """Whether the search found the hold (|Phi(z) - z| at most :data:`HOLD_FOUND`)."""
        return self.residual <= HOLD_FOUND

    @property
    def passes(self) -> bool:
        """Whether the loop has a hold and is stable about it (a run may go ahead)."""
        return self.hold_found and self.stable


def _newton(loop: LoopMap, z: np.ndarray) -> tuple[np.ndarray, float]:
    """Newton's method on Phi(z) - z from z, and the residual it reached: chord steps on
    the last Jacobian (one evaluation each), halved until they reduce the residual; the
    Jacobian renewed where a step made slow progress or none (none on a fresh one ends
    the search)."""
    jac, fresh = loop.jacobian(z), True  # fresh: taken at the current z
    f = loop(z) - z
    residual = float(np.max(np.abs(f)))
    for _ in range(4 * NEWTON_ITERATIONS):
        if residual <= NEWTON_TOLERANCE or not np.isfinite(residual):
            break
        step = np.linalg.lstsq(jac - np.eye(loop.size), f, rcond=None)[0]
        for _ in range(8):  # backtracking
            z_new = z - step
            f_new = loop(z_new) - z_new
            new = float(np.max(np.abs(f_new)))
            if new < residual:
                break
            step = 0.5 * step
        if not new < residual:
            if fresh:
                break  # no descent even on a fresh Jacobian
            jac, fresh = loop.jacobian(z), True
            continue
        slow = not new < 0.5 * residual
        z, f, residual = z_new, f_new, new
        fresh = False
        if slow:
            jac, fresh = loop.jacobian(z), True
    return z, residual


def hold(loop: LoopMap) -> tuple[np.ndarray, float]:
    """The fixed point z* of ``loop`` near its start and |Phi(z*) - z*|: Newton from the
    start, and where that fails, from where :data:`SETTLE_S` of the loop left it (a stable
    loop settles towards its hold)."""
    z, residual = _newton(loop, loop.initial())
    if residual > NEWTON_TOLERANCE:
        settled = loop.initial()
        for _ in range(int(round(SETTLE_S / (loop.steps * loop.dt)))):
            settled = loop(settled)
            if not np.all(np.isfinite(settled)):
                break
        else:
            z2, residual2 = _newton(loop, settled)
            if residual2 < residual:
                z, residual = z2, residual2
    return z, residual


SETTLE_S = 3.0
"""Simulated time the loop runs from its start before a second search for its hold [s]."""


def linearize_loop(s: Scenario, controller_name: str, delay_steps: int = 0) -> SampledLoop:
    """The sampled loop of ``controller_name`` on ``s`` linearized about its hold, with an
    actuator delay of ``delay_steps`` control steps.

    Raises:
        ValueError: a floating-base robot (not covered: see the module docstring).
    """
    if models.controller_robot(s).floating_base and s.gait.walking:
        raise ValueError("the numerical closed-loop check covers a hold: a walking robot's "
                         "loop is periodic")
    found = _HOLDS.get(_key(s, controller_name))
    if found is None:
        base = LoopMap(s, controller_name)
        base(base.initial())
        base.solver_ticks = 0
        base(base.initial())
        if base.solver_ticks and not base.tightened:  # differences would be its tolerance
            found = (None, math.nan, None, base.solver_ticks, base.steps * base.dt)
        else:
            z, residual = hold(base)
            base(z)  # (its efforts at the hold)
            found = (z, residual, base.last_tau.copy(), 0, base.steps * base.dt)
        _HOLDS[_key(s, controller_name)] = found
    z0, residual, effort, iterative, period = found
    if z0 is None:
        return SampledLoop(math.nan, complex(math.nan, math.nan), period, int(delay_steps),
                           math.nan, iterative, math.nan)
    loop = LoopMap(s, controller_name, delay_steps)
    if delay_steps:  # the same hold, its efforts queued
        z0 = np.concatenate([z0, np.tile(effort, delay_steps)])
    loop.solver_ticks = 0
    psi = loop.jacobian(z0)
    if loop.robot.floating_base:
        psi = loop.on_contacts(z0, psi)
    eig = np.linalg.eigvals(psi)
    worst = eig[int(np.argmax(np.abs(eig)))]
    period = loop.steps * loop.dt
    pole = complex(np.log(complex(worst)) / period) if worst != 0 else complex(-math.inf)
    limit = np.asarray(loop.robot.effort_limit, float)
    finite = np.isfinite(limit) & (limit > 0)
    margin = float(np.min((limit[finite] - np.abs(effort[finite])) / limit[finite])) \
        if finite.any() else math.inf
    return SampledLoop(float(np.abs(worst)), pole, period, int(delay_steps), residual,
                       loop.solver_ticks, margin, len(loop.robot.contact_frames))


def delay_margin(s: Scenario, controller_name: str, max_steps: int = 20) -> int | None:
    """The largest actuator delay [control steps] up to ``max_steps`` at which the hold
    is stable (-1: unstable without delay), or None when it is stable up to ``max_steps``.
    Stability is taken to be lost once as the delay grows: delays 1, 2, 4, ... are tried
    until one is unstable, then bisection between it and the last stable one (the map's
    state grows with the delay, so the short delays are the cheap ones to try)."""
    if not cached_loop(s, controller_name, 0).stable:
        return -1
    low, high, delay = 0, None, 1
    while delay < max_steps:
        if not cached_loop(s, controller_name, delay).stable:
            high = delay
            break
        low, delay = delay, 2 * delay
    if high is None:
        if cached_loop(s, controller_name, max_steps).stable:
            return None
        high = max_steps
    while high - low > 1:  # stable at low, unstable at high
        middle = (low + high) // 2
        if cached_loop(s, controller_name, middle).stable:
            low = middle
        else:
            high = middle
    return low


_CACHE: dict[tuple[str, str, int], SampledLoop] = {}
_HOLDS: dict[tuple[str, str], tuple] = {}
"""Per scenario and controller: (z*, residual, efforts at z*, iterative ticks, period)."""


def _key(s: Scenario, controller_name: str) -> tuple[str, str]:
    return json.dumps(s.to_dict(), sort_keys=True, default=str), controller_name


def cached_loop(s: Scenario, controller_name: str, delay_steps: int = 0) -> SampledLoop:
    """:func:`linearize_loop`, remembered per scenario (its full text), controller and
    delay within the process: a run's refusal check and its ``checks.json`` share one."""
    key = (*_key(s, controller_name), int(delay_steps))
    if key not in _CACHE:
        _CACHE[key] = linearize_loop(s, controller_name, delay_steps)
    return _CACHE[key]


def differentiable(loop: SampledLoop) -> bool:
    """Whether ``loop`` was linearized (no iterative solver on its ticks at the start)."""
    return not math.isnan(loop.spectral_radius)


ITERATIVE = ("the allocator's ticks at the hold run an iterative QP solve (no exact "
             "shortcut applies) on a backend other than ProxSuite, so differences of the "
             "loop would measure its tolerance: run it and read the warnings l1wbc run "
             "prints")
"""Why a loop is not linearized (:func:`differentiable` false)."""


def describe(loop: SampledLoop) -> str:
    """One line on ``loop``: the spectral radius's period and the least-damped pole, or
    that no hold was found."""
    if not loop.hold_found:
        return (f"no hold found near the start (the search stopped at |Phi(z) - z| = "
                f"{loop.residual:.3g}): the loop has no equilibrium at the start reference "
                "nearby, or only one with an actuator on its limit")
    pole = loop.least_damped
    held = (f" (its {loop.contacts} feet held; on the states that keep them where they "
            "stand)" if loop.contacts else "")
    text = (f"the run's plant{held}, controller and allocator stepped and differentiated "
            f"about the hold: spectral radius over {loop.period * 1e3:g} ms; least-damped pole "
            f"{pole.real:.4g}{pole.imag:+.4g}j 1/s ({abs(pole.imag) / (2 * math.pi):.3g} Hz)")
    if loop.solver_ticks:
        text += (f"; ProxSuite solved {loop.solver_ticks} of the differenced ticks' QPs, to "
                 f"{QP_TOLERANCE:g}")
    return text


def refusal(s: Scenario, controller_name: str) -> str:
    """Why ``controller_name`` must not run on ``s`` ("" when its hold is stable): the
    reason, with the gains and the expected mass that set the loop."""
    loop = cached_loop(s, controller_name)
    if not differentiable(loop) or loop.passes:
        return ""
    c = s.controller
    gains = (f"controller.kpd = {c.kpd if c.kpd is not None else 'the paper default'}, "
             f"controller.expected_mass = {c.expected_mass:g} kg")
    if controller_name.split("@")[0] != "pd":
        gains += f", controller.l1.k = {c.l1.k:g}"
    what = ("has no hold at the start reference within the actuators' limits"
            if not loop.hold_found else
            f"is unstable about its hold (spectral radius {loop.spectral_radius:.4f} over "
            f"{loop.period * 1e3:g} ms, a pole at {loop.least_damped.real:+.3g} 1/s, "
            f"{abs(loop.least_damped.imag) / (2 * math.pi):.3g} Hz)")
    return (f"its closed loop {what} with {gains}: change them (l1wbc check prints the "
            "loop), or run it anyway with --allow-unstable")


HOLD_FOUND = 1e-8
"""|Phi(z) - z| below which the hold counts as found [state units]."""

"""Many runs of the paper's robot stepped together: :func:`simulate` over arrays of cases.

:func:`simulate_batch` runs one controller on B scenarios that differ in their numbers
(masses, gravity, command, start, pushes, noise, faults, gains, L1 designs) and returns the
B logs :func:`scenarios.runner.simulate` would return, computed with every per-tick quantity
an array over the cases: the plant's closed-form dynamics (:mod:`robots.planar_arm_batch`,
checked against Pinocchio), the L1 loops (:mod:`l1.batch`), the Cartesian PD and the
J^T allocation with its limits. The tick is the runner's, step for step (noise, sensor
delay, dropout, allocation, actuator delay, logging, divergence check, RK4 or semi-implicit
Euler with the push at every stage); results agree with :func:`simulate` to rounding (a
test runs a mixed grid both ways).

What batches (:func:`batch_reason` says why a case does not): the planar robot with the
built-in ``pd``, ``l1``, ``l1pd`` and ``l1pd_ff`` controllers and the ``jt`` allocation. QP
allocators, URDF robots and plug-in controllers run one case at a time. Cases step
together when :func:`batch_key` agrees (same controller, duration, control period,
integrator, substeps and L1 filter order).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from l1.batch import L1Batch, batched_dot
from robots.planar_arm_batch import PlanarArmBatch
from robots.plant import rk4_step
from scenarios import build, models
from scenarios.config import Scenario
from scenarios.log import RunLog
from scenarios.runner import DIVERGENCE_ERROR_M, DIVERGENCE_SPEED, run_meta
from scenarios.validation import split_controller_spec

BATCH_CONTROLLERS = ("pd", "l1", "l1pd", "l1pd_ff")
"""Controllers the batched path implements (the rest run case by case)."""


def batch_reason(s: Scenario, controller: str) -> str:
    """Why ``controller`` on ``s`` cannot run batched ("" when it can)."""
    name, allocator = split_controller_spec(controller)
    allocator = allocator or s.controller.allocator
    if s.robot.kind != "planar_arm":
        return f"robot kind {s.robot.kind!r} (the batched plant is the planar robot's)"
    if name not in BATCH_CONTROLLERS:
        return f"controller {name!r} is not one of {BATCH_CONTROLLERS}"
    if allocator != "jt":
        return f"allocator {allocator!r} (only jt is batched)"
    return ""


def batch_key(s: Scenario, controller: str) -> tuple:
    """Cases with equal keys can be stepped in one batch."""
    order = (build.l1_design(s).control_law_discrete.A.shape
             if split_controller_spec(controller)[0] != "pd" else ())
    return (controller, s.duration, s.controller.control_period, s.plant.integrator,
            s.plant.substeps, order)


def simulate_batch(scenarios: Sequence[Scenario], controller: str) -> list[RunLog]:
    """Run ``controller`` on every scenario of ``scenarios`` (one batch key); their logs."""
    keys = {batch_key(s, controller) for s in scenarios}
    if len(keys) != 1:
        raise ValueError(f"one batch needs one batch_key, got {len(keys)}")
    for s in scenarios:
        if reason := batch_reason(s, controller):
            raise ValueError(f"{s.name}: cannot batch: {reason}")
    return _Batch(list(scenarios), controller).run()


class _Batch:
    """The arrays of one batch and its tick (the runner's, over B cases)."""

    def __init__(self, scenarios: list[Scenario], controller: str) -> None:
        self.scenarios, self.controller = scenarios, controller
        s0 = scenarios[0]
        self.b = b = len(scenarios)
        self.dt = s0.controller.control_period
        self.steps = int(round(s0.duration / self.dt))
        self.plant = PlanarArmBatch([models.plant_params(s) for s in scenarios])
        self.model = PlanarArmBatch([models.controller_params(s) for s in scenarios])
        name = split_controller_spec(controller)[0]
        self.drive = None if name == "pd" else build.DRIVE_OF[name]
        self.kpd = np.stack([build.kpd(s, 2) for s in scenarios])
        self.l1 = None if self.drive is None else L1Batch([build.l1_design(s)
                                                          for s in scenarios])
        self.k_g = None if self.l1 is None else np.stack([d.k_g for d in self.l1.designs])
        self.limit = np.stack([np.full(2, np.inf) if s.plant.effort_limit is None
                               else np.asarray(s.plant.effort_limit, float) for s in scenarios])
        self.q0 = np.stack([models.initial_configuration(s) for s in scenarios])
        self.sensor_delay = np.array([s.faults.sensor_delay_steps for s in scenarios])
        self.actuator_delay = np.array([s.faults.actuator_delay_steps for s in scenarios])
        self.dropout = np.array([s.faults.dropout_probability for s in scenarios])
        self._push(scenarios)
        self._rk_vel, self._rk_acc = np.empty((4, b, 2)), np.empty((4, b, 2))

    def _push(self, scenarios: list[Scenario]) -> None:
        """Per-case push parameters of build.push: f(t) = (A sin(w t) + step [t >= t_s]
        + pulse [t_p <= t < t_p + T_p]) d_x."""
        rows = []
        for s in scenarios:
            d = s.disturbance
            direction = np.asarray(d.direction, float) / np.linalg.norm(d.direction)
            rows.append((d.amplitude, 2.0 * math.pi * d.frequency, d.step_amplitude,
                         d.step_time, d.pulse_amplitude, d.pulse_time,
                         d.pulse_time + d.pulse_duration, *direction))
        p = np.array(rows)
        self.push_amp, self.push_omega, self.push_step, self.push_time = p[:, :4].T
        self.pulse_amp, self.pulse_start, self.pulse_end = p[:, 4:7].T
        self.push_dir = p[:, 7:]
        self.any_push = bool(((p[:, 0] != 0.0) | (p[:, 2] != 0.0)
                              | ((p[:, 4] != 0.0) & (p[:, 6] > p[:, 5]))).any())

    def push_force(self, t: float | np.ndarray) -> np.ndarray:
        """Push magnitudes (B,) [N] at time t (times the direction gives the force); a
        column of times (T, 1) gives (T, B)."""
        return (self.push_amp * np.sin(self.push_omega * t)
                + np.where(t >= self.push_time, self.push_step, 0.0)
                + np.where((t >= self.pulse_start) & (t < self.pulse_end), self.pulse_amp,
                           0.0))

    # --- the run ---------------------------------------------------------------------

    def run(self) -> list[RunLog]:
        b, steps, dt = self.b, self.steps, self.dt
        q, v = self.q0.copy(), np.zeros((b, 2))
        position, velocity, _ = self.model.tip(q, v)
        x0 = _interleave(position[:, 0::2], velocity)
        t = np.arange(steps) * dt
        r = np.empty((b, steps, 2))
        r_dot = np.empty((b, steps, 2))
        for j, s in enumerate(self.scenarios):
            r[j], r_dot[j] = build.command(s, position[j, 0::2]).trajectory(t)
        r_pd = np.empty((b, steps, 4))
        r_pd[:, :, 0::2], r_pd[:, :, 1::2] = r, r_dot
        noise = self._noise(steps)
        draws = self._dropout_draws(steps)
        log = {name: np.zeros((b, steps, width)) for name, width in
               (("q", 2), ("v", 2), ("X", 4), ("X_measured", 4), ("u", 2), ("u_applied", 2),
                ("tau", 2), ("sigma", 0 if self.l1 is None else self.l1.n), ("push", 3),
                ("ee", 3))}
        if self.any_push:
            magnitude = self.push_force(t[:, None]).T  # (B, steps)
            log["push"][:] = magnitude[..., None] * self.push_dir[:, None, :]
        if self.l1 is not None:
            self.l1.reset(x0)
        samples = np.empty((steps, b, 4))  # what the sensors gave, for the delayed reads
        commands = np.empty((steps, b, 2))  # efforts and their task forces, for the delay
        realized = np.empty((steps, b, 2))
        cases = np.arange(b)
        sensor_delayed, actuator_delayed = self.sensor_delay.any(), self.actuator_delay.any()
        held = x0.copy()
        alive = np.ones(b, bool)
        clock = 0.0  # the plant's own time, as robots.plant.PlantState.t
        done = np.full(b, steps)
        messages = [""] * b
        with np.errstate(all="ignore"):  # a diverged case may overflow before it is frozen
            for i in range(steps):
                position, velocity, jacobian = self.model.tip(q, v)
                x_true = _interleave(position[:, 0::2], velocity)
                samples[i] = x_true if noise is None else x_true + noise[:, i]
                if sensor_delayed:
                    lag = i - self.sensor_delay
                    seen = np.where((lag >= 0)[:, None], samples[np.maximum(lag, 0), cases], x0)
                else:
                    seen = samples[i]
                if draws is None:
                    held = seen
                else:
                    keep = (self.dropout == 0.0) | (draws[:, i] >= self.dropout)
                    held = np.where(keep[:, None], seen, held)
                force, sigma = self._command(held, r[:, i], r_pd[:, i])
                tau, applied = self._allocate(force, jacobian)
                if self.l1 is not None:
                    self.l1.commit(applied)
                commands[i], realized[i] = tau, applied
                if actuator_delayed:
                    lag = i - self.actuator_delay
                    late = (lag >= 0)[:, None]
                    tau_sent = np.where(late, commands[np.maximum(lag, 0), cases], 0.0)
                    applied_sent = np.where(late, realized[np.maximum(lag, 0), cases], 0.0)
                else:
                    tau_sent, applied_sent = tau, applied
                rows = log["q"][:, i], log["v"][:, i], log["X"][:, i], log["X_measured"][:, i]
                for row, value in zip(rows, (q, v, x_true, held), strict=True):
                    row[:] = value
                log["u"][:, i], log["u_applied"][:, i], log["tau"][:, i] = (force, applied_sent,
                                                                           tau_sent)
                log["sigma"][:, i], log["ee"][:, i] = sigma, position
                error = position[:, 0::2] - r[:, i]
                bad = alive & ~self._plausible(error, v, tau_sent)
                for j in np.flatnonzero(bad):
                    done[j] = i + 1
                    messages[j] = (f"{self.controller} diverged at t = {t[i]:.3f} s (tool error "
                                   f"{np.linalg.norm(error[j]):.3g} m, max joint speed "
                                   f"{np.max(np.abs(v[j])):.3g}); stopped")
                alive &= ~bad
                if not alive.any():
                    break
                q, v, clock = self._step(q, v, tau_sent, clock)
                q[~alive], v[~alive] = self.q0[~alive], 0.0  # frozen: finite, never logged
        return self._logs(log, t, r, r_pd, done, messages)

    def _command(self, x: np.ndarray, r: np.ndarray, r_pd: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Task forces (B, 2) [N] and the L1 estimates (B, n) (empty for pd)."""
        if self.drive is None:
            return batched_dot(self.kpd, r_pd - x), np.zeros((self.b, 0))
        if self.drive == "pd":
            drive = batched_dot(self.kpd, r_pd - x)
        else:
            drive = batched_dot(self.k_g, r)
            if self.drive == "pd+kg":
                drive = batched_dot(self.kpd, r_pd - x) + drive
        return self.l1.compute(x, drive), self.l1.sigma

    def _allocate(self, force: np.ndarray, jacobian: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """J^T F clipped to the limits, and the task force the clipped efforts realize."""
        tau = np.einsum("bji,bj->bi", jacobian, force)
        clipped = np.clip(tau, -self.limit, self.limit)
        saturated = (clipped != tau).any(axis=1)
        if not saturated.any():
            return tau, force
        applied = force.copy()
        applied[saturated] = np.linalg.solve(np.swapaxes(jacobian[saturated], 1, 2),
                                             clipped[saturated][..., None])[..., 0]
        return clipped, applied

    @staticmethod
    def _plausible(error: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Per case: the runner's divergence test (False for NaN anywhere)."""
        within = np.einsum("bi,bi->b", error, error) <= DIVERGENCE_ERROR_M ** 2
        finite = np.isfinite(np.einsum("bi,bi->b", tau, tau))
        return within & finite & (np.max(np.abs(v), axis=1) <= DIVERGENCE_SPEED)

    def _step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t: float
              ) -> tuple[np.ndarray, np.ndarray, float]:
        """The plant over one control period from its clock t [s]: efforts clipped, then
        RK4 / Euler substeps (the push at every stage time, all of this period's at once);
        returns q, v and the clock."""
        tau = np.clip(tau, -self.limit, self.limit)
        s0 = self.scenarios[0]
        n, h = s0.plant.substeps, self.dt / s0.plant.substeps
        starts = []  # the plant's clock, accumulated substep by substep as Plant.step does
        for _ in range(n):
            starts.append(t)
            t += h
        pushes = None
        if self.any_push:  # rows: substep j at t_j, t_j + h/2, t_j + h
            times = np.array([(t_j, t_j + 0.5 * h, t_j + h) for t_j in starts]).ravel()
            pushes = (self.push_force(times[:, None]) * self.push_dir[:, 0]).reshape(n, 3, -1)
        for j in range(n):
            stage = None if pushes is None else pushes[j]
            if s0.plant.integrator == "rk4":
                q, v = self._rk4(q, v, tau, h, stage)
            else:
                v = v + h * self.plant.acceleration(q, v, tau, None if stage is None
                                                    else stage[0])
                q = q + v * h
        return q, v, t

    def _rk4(self, q, v, tau, h, push):
        """One RK4 step of every case (:func:`robots.plant.rk4_step`, the plant's own), the
        push at the stage times t, t + h/2, t + h (rows of ``push``)."""
        stages = (None, None, None) if push is None else tuple(push)
        return rk4_step(self.plant.acceleration, q, v, tau, h, stages, np.add, self._rk_vel,
                        self._rk_acc)

    # --- inputs drawn up front, outputs cut per case -----------------------------------

    def _noise(self, steps: int) -> np.ndarray | None:
        """Each case's measurement noise (B, steps, 4), as the runner draws it."""
        stds = np.array([[s.noise.position_std, s.noise.velocity_std] * 2
                         for s in self.scenarios])
        if not stds.any():
            return None
        return np.stack([np.random.default_rng(s.noise.seed).normal(0.0, 1.0, (steps, 4)) * std
                         for s, std in zip(self.scenarios, stds, strict=True)])

    def _dropout_draws(self, steps: int) -> np.ndarray | None:
        """Each case's uniform draws, one per tick (the runner draws them one at a time)."""
        if not (self.dropout > 0.0).any():
            return None
        return np.stack([np.random.default_rng(s.faults.seed).random(steps)
                         for s in self.scenarios])

    def _logs(self, log: dict[str, np.ndarray], t: np.ndarray, r: np.ndarray,
              r_pd: np.ndarray, done: np.ndarray, messages: list[str]) -> list[RunLog]:
        out = []
        for j, s in enumerate(self.scenarios):
            n = int(done[j])
            arrays = {"t": t[:n].copy(), "r": r[j, :n].copy(), "r_pd": r_pd[j, :n].copy()}
            arrays |= {name: a[j, :n].copy() for name, a in log.items()}
            meta = run_meta(s, models.controller_robot(s), models.plant_robot(s))
            out.append(RunLog(controller=self.controller, scenario=s.to_dict(), arrays=arrays,
                              status="diverged" if messages[j] else "ok",
                              message=messages[j], meta=meta))
        return out


def _interleave(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """(B, k) positions and velocities -> (B, 2k) [p_1, v_1, p_2, v_2, ...]."""
    out = np.empty((position.shape[0], 2 * position.shape[1]))
    out[:, 0::2], out[:, 1::2] = position, velocity
    return out

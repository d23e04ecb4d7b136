"""Closed-loop simulation of one scenario with one controller.

Per control step k (t_k = k dt): the plant's state is measured (task state with the
scenario's noise, possibly delayed by ``faults.sensor_delay_steps`` or lost with
probability ``faults.dropout_probability``, in which case the last sample is held), the
task-space controller computes a force, the allocator turns it into efforts, the
controller is told which force those efforts realize, and the plant integrates over dt
with the efforts held (reaching it ``faults.actuator_delay_steps`` steps late; until
the first command arrives the actuators give zero). A run that leaves the plausible envelope
(non-finite state, EE error above ``DIVERGENCE_ERROR_M``) stops there; the log keeps
everything computed up to that step and says when and why.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from robots.plant import Plant
from scenarios import build
from scenarios.config import Scenario, split_controller_spec
from scenarios.log import RunLog

DIVERGENCE_ERROR_M = 1.0
"""An end-effector error above this [m] stops the run as diverged."""
DIVERGENCE_SPEED = 100.0
"""A joint speed above this [m/s or rad/s] stops the run as diverged."""


def simulate(s: Scenario, controller_name: str) -> RunLog:
    """Run ``controller_name`` (``NAME`` or ``NAME@ALLOCATOR``) on ``s``; return its log."""
    plant_robot = build.plant_robot(s)
    ctrl_robot = build.controller_robot(s)
    plant = Plant(plant_robot, build.initial_configuration(s), integrator=s.plant.integrator,
                  substeps=s.plant.substeps, push=build.push(s))
    name, allocator_name = split_controller_spec(controller_name)
    controller = build.task_controller(name, s)
    allocator = build.allocator(s, allocator_name)
    allocator.reset(ctrl_robot)
    rng = np.random.default_rng(s.noise.seed)
    dropout_rng = np.random.default_rng(s.faults.seed)
    noise_std = np.tile([s.noise.position_std, s.noise.velocity_std], 2)
    faults = s.faults

    nv, k = plant_robot.model.nv, ctrl_robot.task_dim
    dt = s.controller.control_period
    steps = int(round(s.duration / dt))
    kin = ctrl_robot.kinematics(plant.state.q, plant.state.v)
    reference = build.command(s, kin.position)
    push = plant.push
    controller.reset(kin.state)
    sensor_line = deque([kin.state] * (faults.sensor_delay_steps + 1),
                        maxlen=faults.sensor_delay_steps + 1)
    # (efforts, the task force they realize) on their way to the plant
    actuator_line = deque([(np.zeros(nv), np.zeros(ctrl_robot.task_dim))]
                          * faults.actuator_delay_steps)
    held = kin.state

    n_sigma = getattr(getattr(controller, "design", None), "n", 0)
    arrays = {
        "t": np.zeros(steps), "q": np.zeros((steps, plant_robot.model.nq)),
        "v": np.zeros((steps, nv)), "X": np.zeros((steps, 2 * k)),
        "X_measured": np.zeros((steps, 2 * k)), "r": np.zeros((steps, k)),
        "r_pd": np.zeros((steps, 2 * k)), "u": np.zeros((steps, k)),
        "u_applied": np.zeros((steps, k)), "tau": np.zeros((steps, nv)),
        "sigma": np.zeros((steps, n_sigma)), "push": np.zeros((steps, 3)),
        "ee": np.zeros((steps, 3)),
    }
    qp_info: list[dict] = []
    status, message, done = "ok", "", steps
    axes = list(ctrl_robot.task_axes)
    for i in range(steps):
        t = i * dt
        q, v = plant.state.q, plant.state.v
        kin = ctrl_robot.kinematics(q, v)
        x_true = kin.state
        sample = x_true + rng.normal(0.0, 1.0, x_true.shape) * noise_std if noise_std.any() \
            else x_true
        sensor_line.append(sample)
        if faults.dropout_probability == 0.0 or dropout_rng.random() >= \
                faults.dropout_probability:
            held = sensor_line[0]
        x_meas = held
        ref = reference(t)
        cmd = controller.command(x_meas, ref)
        result = allocator.allocate(cmd.force, kin, q, v)
        controller.observe_applied(result.applied_force)
        if result.info:
            qp_info.append(result.info)

        arrays["t"][i] = t
        arrays["q"][i], arrays["v"][i] = q, v
        arrays["X"][i], arrays["X_measured"][i] = x_true, x_meas
        arrays["r"][i], arrays["r_pd"][i] = ref.position, ref.pd
        actuator_line.append((result.tau, result.applied_force))
        tau, applied = actuator_line.popleft()
        arrays["u"][i], arrays["u_applied"][i] = cmd.force, applied
        arrays["tau"][i] = tau
        arrays["sigma"][i] = cmd.sigma
        if push is not None:
            arrays["push"][i] = push(t)
        arrays["ee"][i, axes] = kin.position

        error = np.linalg.norm(kin.position - ref.position)
        if not (np.all(np.isfinite(x_true)) and np.all(np.isfinite(tau))) \
                or error > DIVERGENCE_ERROR_M or np.max(np.abs(v)) > DIVERGENCE_SPEED:
            status = "diverged"
            message = (f"{controller_name} diverged at t = {t:.3f} s (EE error {error:.3g} m, "
                       f"max joint speed {np.max(np.abs(v)):.3g}); stopped")
            done = i + 1
            break
        plant.step(tau, dt)

    if done < steps:
        arrays = {name: a[:done] for name, a in arrays.items()}
    return RunLog(controller=controller_name, scenario=s.to_dict(), arrays=arrays,
                  status=status, message=message, qp_info=qp_info)

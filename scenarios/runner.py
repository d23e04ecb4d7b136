"""Closed-loop simulation of one scenario with one controller, on any robot.

Per control step k (t_k = k dt): the plant's state is measured; ONE kinematics pass of the
controller's model (:class:`robots.kinematics.Kinematics`) serves the controller, the
allocator and the log. The task state gets the scenario's noise, possibly delayed by
``faults.sensor_delay_steps`` or lost with probability ``faults.dropout_probability`` (the
last sample is then held); the task-space controller computes a force, the allocator
turns it into actuated efforts, the controller is told which force those efforts realize,
and the plant integrates over dt with the efforts held (reaching it
``faults.actuator_delay_steps`` steps late; until the first command arrives the actuators
give zero). The plant saturates the efforts at its actuator limits.

A run that leaves the plausible envelope (non-finite state, tool error above
``DIVERGENCE_ERROR_M``, a joint speed above ``DIVERGENCE_SPEED``, or a legged robot that
falls or whose foot slips beyond ``SLIP_LIMIT_M``: status ``"fell"``) stops there; the
log keeps everything computed up to that step and says when and why.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict

import numpy as np

from robots.plant import Plant
from scenarios import build
from scenarios.config import Scenario, split_controller_spec
from scenarios.log import RunLog
from scenarios.plots import qp_arrays

DIVERGENCE_ERROR_M = 1.0
"""A tool error above this [m] stops the run as diverged."""
DIVERGENCE_SPEED = 100.0
"""A joint speed above this [m/s or rad/s] stops the run as diverged."""
FALL_HEIGHT_RATIO = 0.6
"""A trunk below this fraction of its start height has fallen."""
FALL_TILT_DEG = 45.0
"""A trunk tilted more than this from upright has fallen [deg]."""
SLIP_LIMIT_M = 0.05
"""A foot that has slipped more than this [m] has lost its footing: the run stops."""


def make_plant(s: Scenario, robot, q0: np.ndarray):
    """The scenario's plant: ABA + RK4 without contacts, a contact plant with them."""
    if not robot.contact_frames:
        return Plant(robot, q0, integrator=s.plant.integrator, substeps=s.plant.substeps,
                     push=build.push(s), effort_limit=robot.effort_limit)
    common = dict(model=robot.model, contact_frames=list(robot.contact_frames), q0=q0,
                  mu=s.plant.friction, effort_limit=robot.effort_limit,
                  actuated=robot.actuated, push=build.push(s), foot_radius=0.0)
    if s.plant.contact_model == "mujoco":
        from robots.mujoco_plant import MujocoContactPlant

        return MujocoContactPlant(**common, **build.mujoco_options(s))
    from robots.contact_plant import ContactPlant

    return ContactPlant(**common)


def simulate(s: Scenario, controller_name: str) -> RunLog:
    """Run ``controller_name`` (``NAME`` or ``NAME@ALLOCATOR``) on ``s``; return its log."""
    plant_robot = build.plant_robot(s)
    ctrl_robot = build.controller_robot(s)
    q0 = build.initial_configuration(s)
    plant = make_plant(s, plant_robot, q0)
    name, allocator_name = split_controller_spec(controller_name)
    controller = build.task_controller(name, s)
    allocator = build.allocator(s, allocator_name)
    allocator.reset(ctrl_robot)
    rng = np.random.default_rng(s.noise.seed)
    dropout_rng = np.random.default_rng(s.faults.seed)
    k = ctrl_robot.task_dim
    noise_std = np.tile([s.noise.position_std, s.noise.velocity_std], k)
    faults = s.faults

    na, nc = ctrl_robot.na, len(ctrl_robot.contact_frames)
    dt = s.controller.control_period
    steps = int(round(s.duration / dt))
    kin = ctrl_robot.kinematics(plant.state.q, plant.state.v)
    task = kin.task
    reference = build.command(s, task.position)
    push = build.push(s)
    controller.reset(task.state)
    sensor_line = deque([task.state] * (faults.sensor_delay_steps + 1),
                        maxlen=faults.sensor_delay_steps + 1)
    # (efforts, the task force they realize) on their way to the plant
    actuator_line = deque([(np.zeros(na), np.zeros(k))] * faults.actuator_delay_steps)
    held = task.state
    trunk0 = _trunk(kin) if ctrl_robot.floating_base else None

    n_sigma = getattr(getattr(controller, "design", None), "n", 0)
    arrays = {
        "t": np.zeros(steps), "q": np.zeros((steps, plant_robot.model.nq)),
        "v": np.zeros((steps, plant_robot.model.nv)), "X": np.zeros((steps, 2 * k)),
        "X_measured": np.zeros((steps, 2 * k)), "r": np.zeros((steps, k)),
        "r_pd": np.zeros((steps, 2 * k)), "u": np.zeros((steps, k)),
        "u_applied": np.zeros((steps, k)), "tau": np.zeros((steps, na)),
        "sigma": np.zeros((steps, n_sigma)), "push": np.zeros((steps, 3)),
        "ee": np.zeros((steps, 3)),
    }
    if nc:
        arrays |= {"contact_force": np.zeros((steps, nc, 3)),
                   "in_contact": np.zeros((steps, nc), dtype=bool),
                   "slip": np.zeros((steps, nc)), "trunk": np.zeros((steps, 6))}
    qp_info: list[dict] = []
    status, message, done = "ok", "", steps
    first_failure: float | None = None
    axes = ctrl_robot.axes_index
    tool = ctrl_robot.ee_frame_id
    for i in range(steps):
        t = i * dt
        q, v = plant.state.q, plant.state.v
        kin = ctrl_robot.kinematics(q, v, t)
        task = kin.task
        x_true = task.state
        sample = x_true + rng.normal(0.0, 1.0, x_true.shape) * noise_std if noise_std.any() \
            else x_true
        sensor_line.append(sample)
        if faults.dropout_probability == 0.0 or dropout_rng.random() >= \
                faults.dropout_probability:
            held = sensor_line[0]
        x_meas = held
        ref = reference(t)
        cmd = controller.command(x_meas, ref)
        result = allocator.allocate(cmd.force, kin)
        controller.observe_applied(result.applied_force)
        if result.info:
            qp_info.append(result.info)
            if first_failure is None and result.info.get("fallback"):
                first_failure = t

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
        if axes == [0, 1, 2]:
            arrays["ee"][i] = task.position
        else:
            arrays["ee"][i] = kin.position(tool)
        fell = ""
        if nc:
            report = plant.contact_report()
            arrays["contact_force"][i] = report.force
            arrays["in_contact"][i] = report.in_contact
            arrays["slip"][i] = report.slip
            trunk = arrays["trunk"][i] = _trunk(kin)
            fell = _fall(trunk, trunk0)
            if not fell and report.slip.max() > SLIP_LIMIT_M:
                foot = ctrl_robot.contact_frames[int(report.slip.argmax())]
                fell = f"{foot} slipped {1e3 * report.slip.max():.0f} mm: footing lost"

        error = np.linalg.norm(task.position - ref.position)
        if not (np.all(np.isfinite(x_true)) and np.all(np.isfinite(tau))) \
                or error > DIVERGENCE_ERROR_M or np.max(np.abs(v)) > DIVERGENCE_SPEED or fell:
            status = "fell" if fell else "diverged"
            why = fell or (f"tool error {error:.3g} m, max joint speed "
                           f"{np.max(np.abs(v)):.3g}")
            if first_failure is not None:
                why += f"; the QP first failed at t = {first_failure:.3f} s"
            message = f"{controller_name} {status} at t = {t:.3f} s ({why}); stopped"
            done = i + 1
            break
        plant.step(tau, dt)

    if done < steps:
        arrays = {name: a[:done] for name, a in arrays.items()}
    if qp_info:
        arrays |= qp_arrays(qp_info)
    meta = {"axes": list(ctrl_robot.axis_names), "robot": ctrl_robot.name,
            "actuators": list(ctrl_robot.actuated_joint_names),
            "effort_limit": [float(x) for x in plant_robot.effort_limit],
            "contacts": list(ctrl_robot.contact_frames)}
    if s.robot.kind == "urdf":  # what a viewer needs to rebuild the robot (robots.viz)
        meta["urdf_spec"] = asdict(build.robot_spec(s)) | {"object_mass": s.plant.object_mass}
    return RunLog(controller=controller_name, scenario=s.to_dict(), arrays=arrays,
                  status=status, message=message, qp_info=qp_info, meta=meta)


def _trunk(kin) -> np.ndarray:
    """Trunk pose [x, y, z (m), roll, pitch, yaw (rad)] of a free-flyer robot, world frame."""
    import pinocchio as pin

    q = kin.q
    rpy = pin.rpy.matrixToRpy(pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix())
    return np.concatenate([q[:3], rpy])


def _fall(trunk: np.ndarray, start: np.ndarray | None) -> str:
    if start is None:
        return ""
    if trunk[2] < FALL_HEIGHT_RATIO * start[2]:
        return f"trunk height {trunk[2]:.3f} m < {FALL_HEIGHT_RATIO} x start {start[2]:.3f} m"
    tilt = np.degrees(np.max(np.abs(trunk[3:5])))
    if tilt > FALL_TILT_DEG:
        return f"trunk tilted {tilt:.0f} deg"
    return ""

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
log keeps everything computed up to that step and says when and why. So does a run whose
controller or allocator (a plug-in's code, say) raises an exception: status ``"error"``,
the message naming the time, the method and the exception; its last row holds the state
measured at that step and no effort. A plug-in's ``allocate`` result is checked for the
shapes of ``tau`` (one per actuator) and ``applied_force`` (one per task axis).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import numpy as np
from threadpoolctl import threadpool_limits

from robots.kinematics import Kinematics
from robots.plant import Plant
from robots.robot import Robot
from scenarios import build, models
from scenarios.config import Scenario
from scenarios.log import RunLog
from scenarios.plots import qp_arrays
from scenarios.validation import split_controller_spec
from wbc.task_space import Reference

if TYPE_CHECKING:
    from pinocchio import Model

    from robots.contact_plant import ContactPlantProtocol
    from robots.terrain import Ground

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


def make_plant(s: Scenario, robot: Robot, q0: np.ndarray,
               held: bool = False) -> Plant | ContactPlantProtocol:
    """The scenario's plant: ABA + RK4 without contacts, a contact plant with them.
    ``held``: the closed-loop check's (``scenarios/sampled_loop.py``): no push, and the
    contacts held (the Pinocchio plant's ``"sticking"`` solver, whatever
    ``plant.contact_model`` says)."""
    push = None if held else build.push(s)
    if not robot.contact_frames:
        return Plant(robot, q0, integrator=s.plant.integrator, substeps=s.plant.substeps,
                     push=push, effort_limit=robot.effort_limit)
    common = dict(model=robot.model, contact_frames=list(robot.contact_frames), q0=q0,
                  mu=s.plant.friction, effort_limit=robot.effort_limit,
                  actuated=robot.actuated, push=push, foot_radius=0.0,
                  ground=build.ground(s))
    if held:
        from robots.contact_plant import ContactPlant

        return ContactPlant(**common, solver="sticking")
    if s.plant.contact_model == "mujoco":
        from robots.mujoco_plant import MujocoContactPlant

        return MujocoContactPlant(**common, **models.mujoco_options(s),
                                  ground_map=(s.terrain.extent, s.terrain.resolution))
    from robots.contact_plant import ContactPlant

    return ContactPlant(**common)


Progress = Callable[[float], None]
"""Told the simulated time [s] reached, every :data:`PROGRESS_EVERY_S` of it."""

PROGRESS_EVERY_S = 0.05
"""How often a run tells its progress callback, in simulated time [s]."""


def simulate(s: Scenario, controller_name: str, progress: Progress | None = None) -> RunLog:
    """Run ``controller_name`` (``NAME`` or ``NAME@ALLOCATOR``) on ``s``; return its log.

    ``progress``, if given, is called with the simulated time reached every
    :data:`PROGRESS_EVERY_S` and at the end (``l1wbc run`` draws a bar with it).

    The run's BLAS calls use one thread (threadpoolctl): a tick's products are small, and
    on a busy 2-core machine OpenBLAS's second thread on the force MPC's 120 x 120 products
    tripled the walking tick's 99th percentile."""
    with threadpool_limits(limits=1, user_api="blas"):
        log = _simulate(s, controller_name, progress)
    if progress is not None:
        progress(float(len(log.t)) * s.controller.control_period)
    return log


def _simulate(s: Scenario, controller_name: str, progress: Progress | None = None) -> RunLog:
    plant_robot = models.plant_robot(s)
    ctrl_robot = models.controller_robot(s)
    q0 = models.initial_configuration(s)
    plant = make_plant(s, plant_robot, q0)
    name, allocator_name = split_controller_spec(controller_name)
    controller = build.task_controller(name, s)
    allocator = build.allocator(s, allocator_name, controller=name)
    alloc_label = allocator_name or s.controller.allocator
    plugin = ":" in alloc_label  # user code: its results are checked, its errors reported
    after_tick = getattr(allocator, "after_tick", None)  # (optional: see wbc.allocation)
    failure: BaseException | None = None  # raised before the first tick, reported at t = 0
    stage = "allocator.reset"
    try:
        allocator.reset(ctrl_robot)
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - the run's error, see below
        failure = exc  # (a sweep's CaseTimeout is a BaseException: it passes)
    k = ctrl_robot.task_dim
    faults = s.faults
    na, nc = ctrl_robot.na, len(ctrl_robot.contact_frames)
    dt = s.controller.control_period
    steps = int(round(s.duration / dt))

    kin = ctrl_robot.kinematics(plant.state.q, plant.state.v)
    controller.reset(kin.task.state)
    trunk0 = _trunk(kin) if ctrl_robot.floating_base else None
    ground = build.ground(s) if nc else None
    n_sigma = getattr(getattr(controller, "design", None), "n", 0)
    log = _allocate_log(steps, plant_robot.model, k, na, n_sigma, nc)
    # what does not depend on the state is computed for the whole run up front
    log["t"][:] = np.arange(steps) * dt
    log["r"][:], r_dot = build.command(s, kin.task.position, kin.q).trajectory(log["t"])
    log["r_pd"][:, 0::2], log["r_pd"][:, 1::2] = log["r"], r_dot
    noise = _sensor_noise(s, steps, k)
    push = build.push(s)
    if push is not None:
        log["push"][:] = [push(t) for t in log["t"]]
    delay = faults.sensor_delay_steps  # the sample taken `delay` steps ago is the one seen
    sensor_line = deque([kin.task.state] * (delay + 1), maxlen=delay + 1) if delay else None
    dropout_rng = np.random.default_rng(s.faults.seed)
    dropout = faults.dropout_probability
    # (efforts, the task force they realize) on their way to the plant
    actuator_line = deque([(np.zeros(na), np.zeros(k))] * faults.actuator_delay_steps)
    held = kin.task.state

    qp_info: list[dict] = []
    status, message, done = "ok", "", steps
    first_failure: float | None = None
    tool = ctrl_robot.ee_frame_id
    (t_log, q_log, v_log, x_log, xm_log, r_log, rpd_log, u_log, ua_log, tau_log,
     sigma_log, ee_log) = (log[n] for n in ("t", "q", "v", "X", "X_measured", "r", "r_pd",
                                            "u", "u_applied", "tau", "sigma", "ee"))
    report_every = max(1, int(round(PROGRESS_EVERY_S / dt))) if progress else steps + 1
    for i in range(steps):
        t = t_log[i]
        if i % report_every == 0 and i:
            progress(float(t))  # type: ignore[misc]
        q, v = plant.state.q, plant.state.v
        kin = ctrl_robot.kinematics(q, v, t)
        task = kin.task
        x_true = task.state
        sample = x_true if noise is None else x_true + noise[i]
        if sensor_line is not None:
            sensor_line.append(sample)
            sample = sensor_line[0]
        if dropout == 0.0 or dropout_rng.random() >= dropout:
            held = sample
        ref = Reference(r_log[i], r_dot[i], rpd_log[i])
        q_log[i], v_log[i], x_log[i], xm_log[i] = q, v, x_true, held
        ee_log[i] = kin.position(tool)
        try:  # the controller and the allocator (a plug-in's code, perhaps)
            if failure is not None:
                raise failure
            stage = "controller.command"
            cmd = controller.command(held, ref)
            stage = "allocator.allocate"
            result = allocator.allocate(cmd.force, kin)
            if plugin:
                _check_result(result, na, k)
            stage = "controller.observe_applied"
            controller.observe_applied(result.applied_force)
            if after_tick is not None:  # the efforts are out
                stage = "allocator.after_tick"
                after_tick()
            info = result.info
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - a plug-in may not end l1wbc
            status, done = "error", i + 1  # row i: the state measured, no effort applied
            who = f"the allocator {alloc_label!r}" if stage.startswith("allocator") \
                else f"the {name} controller"
            why = " ".join(str(exc).split()) or "no message"
            kept = f"the log keeps the {i} control steps before" if i else \
                "before the first control step"
            message = (f"{controller_name} failed at t = {t:.3f} s: {who} raised "
                       f"{type(exc).__name__} in {stage.split('.')[1]}() ({why}); stopped "
                       f"({kept})")
            break
        if info:
            qp_info.append(info)
            if first_failure is None and info.get("fallback"):
                first_failure = t
        if actuator_line:
            actuator_line.append((result.tau, result.applied_force))
            tau, applied = actuator_line.popleft()
        else:
            tau, applied = result.tau, result.applied_force

        u_log[i], ua_log[i], tau_log[i], sigma_log[i] = cmd.force, applied, tau, cmd.sigma
        fell = _contacts(plant, ctrl_robot, kin, log, i, trunk0, ground) if nc else ""
        error = task.position - ref.position
        if fell or not _plausible(error, v, tau):
            status = "fell" if fell else "diverged"
            why = fell or (f"tool error {np.linalg.norm(error):.3g} m, max joint speed "
                           f"{np.max(np.abs(v)):.3g}")
            if first_failure is not None:
                why += f"; the QP first failed at t = {first_failure:.3f} s"
            message = f"{controller_name} {status} at t = {t:.3f} s ({why}); stopped"
            done = i + 1
            break
        plant.step(tau, dt)

    if done < steps:
        log = {name: a[:done] for name, a in log.items()}
    if qp_info:
        log |= qp_arrays(qp_info)
    return RunLog(controller=controller_name, scenario=s.to_dict(), arrays=log,
                  status=status, message=message, qp_info=qp_info,
                  meta=run_meta(s, ctrl_robot, plant_robot))


def _check_result(result: object, na: int, k: int) -> None:
    """Raise TypeError / ValueError unless a plug-in's ``allocate`` returned an
    AllocationResult-like object with ``tau`` of shape (na,) and ``applied_force`` (k,)."""
    for attr, shape in (("tau", (na,)), ("applied_force", (k,))):
        value = getattr(result, attr, None)
        if value is None:
            raise TypeError(f"allocate() returned {type(result).__name__}, which has no "
                            f"{attr!r} (return a wbc.allocation.AllocationResult)")
        if np.shape(value) != shape:
            raise ValueError(f"allocate() returned {attr} of shape {np.shape(value)}, "
                             f"expected {shape}")


def run_meta(s: Scenario, ctrl_robot: Robot, plant_robot: Robot) -> dict[str, Any]:
    """The log's ``meta``: task axes, robot, actuators, effort limits, contacts (and for a
    URDF robot the spec a viewer rebuilds it from, see robots.viz)."""
    meta = {"axes": list(ctrl_robot.axis_names), "robot": ctrl_robot.name,
            "actuators": list(ctrl_robot.actuated_joint_names),
            "effort_limit": [float(x) for x in plant_robot.effort_limit],
            "contacts": list(ctrl_robot.contact_frames)}
    if s.robot.kind == "urdf":
        meta["urdf_spec"] = asdict(models.robot_spec(s)) | {"object_mass": s.plant.object_mass}
    return meta


def _allocate_log(steps: int, model: Model, k: int, na: int, n_sigma: int,
                  nc: int) -> dict[str, np.ndarray]:
    """The log's arrays (see :mod:`scenarios.log`), one row per control step."""
    log = {"t": np.zeros(steps), "q": np.zeros((steps, model.nq)),
           "v": np.zeros((steps, model.nv)), "X": np.zeros((steps, 2 * k)),
           "X_measured": np.zeros((steps, 2 * k)), "r": np.zeros((steps, k)),
           "r_pd": np.zeros((steps, 2 * k)), "u": np.zeros((steps, k)),
           "u_applied": np.zeros((steps, k)), "tau": np.zeros((steps, na)),
           "sigma": np.zeros((steps, n_sigma)), "push": np.zeros((steps, 3)),
           "ee": np.zeros((steps, 3))}
    if nc:
        log |= {"contact_force": np.zeros((steps, nc, 3)),
                "in_contact": np.zeros((steps, nc), dtype=bool),
                "slip": np.zeros((steps, nc)), "trunk": np.zeros((steps, 6)),
                "contact_normal_force": np.zeros((steps, nc))}
    return log


def _sensor_noise(s: Scenario, steps: int, k: int) -> np.ndarray | None:
    """Gaussian measurement noise for every step (steps, 2k) [m, m/s], or None.

    Drawn in one call: the same numbers, in the same order, as one draw per step."""
    std = np.tile([s.noise.position_std, s.noise.velocity_std], k)
    if not std.any():
        return None
    return np.random.default_rng(s.noise.seed).normal(0.0, 1.0, (steps, 2 * k)) * std


def _plausible(error: np.ndarray, v: np.ndarray, tau: np.ndarray) -> bool:
    """Tool error within DIVERGENCE_ERROR_M, every joint speed within DIVERGENCE_SPEED
    and finite efforts (False for NaN anywhere). Scalar tests first: |v|^2 <= S^2 bounds
    every |v_i| by S, so the elementwise test runs only when the norm test fails."""
    if not error.dot(error) <= DIVERGENCE_ERROR_M ** 2:
        return False
    if not math.isfinite(tau.dot(tau)):
        return False
    return v.dot(v) <= DIVERGENCE_SPEED ** 2 or bool(np.max(np.abs(v)) <= DIVERGENCE_SPEED)


def _contacts(plant: ContactPlantProtocol, robot: Robot, kin: Kinematics,
              log: dict[str, np.ndarray], i: int, trunk0: np.ndarray | None,
              ground: Ground) -> str:
    """Log the feet's contact report and the trunk pose at step i; why the robot fell
    (a fall or a slip beyond SLIP_LIMIT_M), or ""."""
    report = plant.contact_report()
    log["contact_force"][i] = report.force
    log["contact_normal_force"][i] = report.normal_force
    log["in_contact"][i] = report.in_contact
    log["slip"][i] = report.slip
    trunk = log["trunk"][i] = _trunk(kin)
    fell = _fall(trunk, trunk0, ground)
    if not fell and report.slip.max() > SLIP_LIMIT_M:
        foot = robot.contact_frames[int(report.slip.argmax())]
        fell = f"{foot} slipped {1e3 * report.slip.max():.0f} mm: footing lost"
    return fell


def _trunk(kin: Kinematics) -> np.ndarray:
    """Trunk pose [x, y, z (m), roll, pitch, yaw (rad)] of a free-flyer robot, world frame."""
    import pinocchio as pin

    q = kin.q
    rpy = pin.rpy.matrixToRpy(pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix())
    return np.concatenate([q[:3], rpy])


def _fall(trunk: np.ndarray, start: np.ndarray | None, ground: Ground) -> str:
    """Why the trunk has fallen: its height above the ground below it under
    FALL_HEIGHT_RATIO times the start's, or a tilt over FALL_TILT_DEG; or ""."""
    if start is None:
        return ""
    if ground.flat:
        height, start_height, above = trunk[2], start[2], ""
    else:
        height = trunk[2] - float(ground.height(trunk[0], trunk[1]))
        start_height = start[2] - float(ground.height(start[0], start[1]))
        above = " above the ground"
    if height < FALL_HEIGHT_RATIO * start_height:
        return (f"trunk height{above} {height:.3f} m < {FALL_HEIGHT_RATIO} x start "
                f"{start_height:.3f} m")
    tilt = np.degrees(np.max(np.abs(trunk[3:5])))
    if tilt > FALL_TILT_DEG:
        return f"trunk tilted {tilt:.0f} deg"
    return ""

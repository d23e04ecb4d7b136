"""The tight Python floor of one paper scenario: the same Pinocchio calls, nothing else.

:func:`floor_run` is what a careful person writes by hand for one run of the paper's robot
with ``pd`` or ``l1pd`` and the J^T allocation: preallocated logs, the L1 matrices folded
once, RK4 on Pinocchio's ABA with ``pin.integrate``, no objects per tick, no checks. It is
the baseline against which ``benchmarks/bench_control.py`` reports the library's ratio, and
:func:`check_against` proves it computes the library's trajectory (to 1e-12) so that the
ratio compares like with like.

It deliberately supports only what the paper's scenarios use (no noise, faults, pushes or
effort limits, a ramp command): it is a yardstick, not a second implementation.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from scenarios import build, models
from scenarios.config import Scenario

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def floor_run(s: Scenario, controller: str) -> dict[str, np.ndarray]:
    """q, v and the force command of one run of ``controller`` ("pd" or "l1pd") on ``s``."""
    if controller not in ("pd", "l1pd"):
        raise ValueError(f"the floor covers pd and l1pd, not {controller!r}")
    plant = models.plant_robot(s)
    robot = models.controller_robot(s)
    pm, pd_ = plant.model, plant.data
    cm, cd = robot.model, robot.data
    fid, axes = robot.ee_frame_id, robot.axes_rows
    q = models.initial_configuration(s).copy()
    v = np.zeros(pm.nv)
    dt = s.controller.control_period
    steps = int(round(s.duration / dt))
    substeps = s.plant.substeps
    h = dt / substeps
    hh = 0.5 * h
    weights = np.array([1.0, 2.0, 2.0, 1.0]) * (h / 6.0)
    vel, acc = np.empty((4, pm.nv)), np.empty((4, pm.nv))
    kpd = build.kpd(s, 2)

    pin.forwardKinematics(cm, cd, q)
    pin.updateFramePlacement(cm, cd, fid)
    start = cd.oMf[fid].translation[axes].copy()
    c = s.command
    delta, t0, t1 = np.asarray(c.delta, float), c.t_start, c.t_end
    times = np.arange(steps) * dt
    ramp = np.clip((times - t0) / (t1 - t0), 0.0, 1.0)
    r = start + ramp[:, None] * delta
    rdot = np.where(((times >= t0) & (times < t1))[:, None], delta / (t1 - t0), 0.0)
    rpd = np.empty((steps, 4))
    rpd[:, 0::2], rpd[:, 1::2] = r, rdot

    if controller == "l1pd":
        design = build.l1_design(s)
        ad, bd = design.predictor_discrete
        law = design.control_law_discrete
        af, bf, cf, df = (np.asarray(m) for m in (law.A, law.B, law.C, law.D))
        gamma, every = design.adaptation_gain, design.steps_per_adaptation
        mm = design.m
        bd_u = bd[:, :mm] @ design.omega0   # Xhat input matrix of the applied force
        x_hat = np.zeros(4)
        xf = np.zeros(af.shape[0])
        sigma = np.zeros(4)
        inputs = np.zeros(4 + mm)

    out_q, out_v, out_u = np.empty((steps, pm.nq)), np.empty((steps, pm.nv)), np.empty((steps, 2))
    x = np.empty(4)
    for i in range(steps):
        pin.forwardKinematics(cm, cd, q, v)
        pin.computeJointJacobians(cm, cd)
        pin.updateFramePlacement(cm, cd, fid)
        jac = pin.getFrameJacobian(cm, cd, fid, _LWA)[axes]
        x[0::2] = cd.oMf[fid].translation[axes]
        x[1::2] = pin.getFrameVelocity(cm, cd, fid, _LWA).linear[axes]
        drive = kpd.dot(rpd[i] - x)
        if controller == "pd":
            u = drive
        else:
            if i == 0:
                x_hat[:] = x
            if i % every == 0:
                sigma = gamma.dot(x_hat - x)
            inputs[:4], inputs[4:] = sigma, drive
            u = cf.dot(xf) + df.dot(inputs)
            xf = af.dot(xf) + bf.dot(inputs)
            x_hat = ad.dot(x_hat) + bd_u.dot(u) + bd.dot(sigma)
        tau = u.dot(jac)
        out_q[i], out_v[i], out_u[i] = q, v, u
        for _ in range(substeps):  # RK4; stage rates in the rows of vel and acc
            vel[0] = v
            acc[0] = a = pin.aba(pm, pd_, q, v, tau)
            vel[1] = v2 = v + hh * a
            acc[1] = a = pin.aba(pm, pd_, pin.integrate(pm, q, hh * v), v2, tau)
            vel[2] = v3 = v + hh * a
            acc[2] = a = pin.aba(pm, pd_, pin.integrate(pm, q, hh * v2), v3, tau)
            vel[3] = v4 = v + h * a
            acc[3] = pin.aba(pm, pd_, pin.integrate(pm, q, h * v3), v4, tau)
            q = pin.integrate(pm, q, weights.dot(vel))
            v = v + weights.dot(acc)
    return {"q": out_q, "v": out_v, "u": out_u}


def check_against(s: Scenario, controller: str, log, tol: float = 1e-12) -> float:
    """Largest |q_floor - q_library| over the run; raises if it exceeds ``tol``."""
    floor = floor_run(s, controller)
    gap = float(np.max(np.abs(floor["q"] - log.q)))
    if not gap <= tol:
        raise AssertionError(f"the floor loop drifts from simulate() by {gap:.3g} > {tol}")
    return gap

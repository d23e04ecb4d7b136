"""Linearization, the linearized sampled closed loop, and its delay margin vs simulation."""

from __future__ import annotations

from collections import deque

import numpy as np
import pinocchio as pin
import pytest

from l1.checks import design_report
from l1.closed_loop import analyze, delay_margin, monodromy, step_matrices
from l1.controller import L1AdaptiveController
from l1.design import _zoh, paper_design
from robots import PlanarArmParams, Plant, planar_arm
from robots.linearize import linearize
from robots.planar_arm import configuration
from wbc import CartesianPD, JacobianTranspose, L1Cartesian, Reference

K_PD = np.array([[1000.0, 100.0, 0.0, 0.0], [0.0, 0.0, 1000.0, 100.0]])
Q0 = configuration(0.0, np.pi / 6.0)
DT = 0.001


def _plant(mass: float = 5.0):
    return linearize(planar_arm(PlanarArmParams(object_mass=mass)), Q0)


@pytest.fixture(scope="module")
def plants():
    return {5.0: _plant(5.0), 10.0: _plant(10.0)}


def test_linearization_matches_finite_differences_of_the_nonlinear_plant() -> None:
    robot = planar_arm()
    lp = linearize(robot, Q0)
    push = np.zeros(3)
    plant = Plant(robot, Q0, push=lambda t: push)
    zero = np.zeros(2)
    tau_eq = robot.kinematics(Q0, zero).task.jacobian.T @ lp.u_eq
    np.testing.assert_allclose(plant.acceleration(Q0, zero, tau_eq, 0.0), 0.0, atol=1e-9)
    np.testing.assert_allclose(lp.u_eq, [0.0, (0.4 * 0.5 + 5.0) * 9.81], atol=1e-9)

    def accel(q, v, u, f):
        push[:] = f
        tau = robot.kinematics(q, v).task.jacobian.T @ u
        return plant.acceleration(q, v, tau, 0.0)

    h = 1e-6
    a_fd = np.zeros((2, 4))
    b_fd = np.zeros((2, 2))
    p_fd = np.zeros((2, 3))
    for i in range(2):
        e = np.eye(2)[i] * h
        qp, qm = pin.integrate(robot.model, Q0, e), pin.integrate(robot.model, Q0, -e)
        a_fd[:, i] = (accel(qp, zero, lp.u_eq, 0) - accel(qm, zero, lp.u_eq, 0)) / (2 * h)
        a_fd[:, 2 + i] = (accel(Q0, e, lp.u_eq, 0) - accel(Q0, -e, lp.u_eq, 0)) / (2 * h)
        b_fd[:, i] = (accel(Q0, zero, lp.u_eq + e, 0) - accel(Q0, zero, lp.u_eq - e, 0)) / (2 * h)
    for i in range(3):
        e = np.eye(3)[i] * 1e-3
        p_fd[:, i] = (accel(Q0, zero, lp.u_eq, e) - accel(Q0, zero, lp.u_eq, -e)) / 2e-3
    np.testing.assert_allclose(lp.a[:2], np.hstack([np.zeros((2, 2)), np.eye(2)]))
    np.testing.assert_allclose(lp.a[2:], a_fd, atol=1e-5)
    np.testing.assert_allclose(lp.b[2:], b_fd, atol=1e-6)
    np.testing.assert_allclose(lp.b_push[2:], p_fd, atol=1e-8)
    # Effort form: A_tau is da/d(q, v) at fixed tau; B_tau = [0; M^-1].
    np.testing.assert_allclose(lp.b_tau[2:], np.linalg.inv(robot.mass_matrix(Q0)), atol=1e-12)
    np.testing.assert_allclose(lp.a, lp.a_tau + lp.b_tau @ lp.effort_map()[0], atol=1e-12)
    # At this point the constant u* exactly cancels the gravity stiffness in theta.
    np.testing.assert_allclose(lp.a[2:, 1], 0.0, atol=1e-6)
    # Measurement: X = [x, xdot, z, zdot] deviations.
    x = np.array([1e-4, -2e-4, 3e-4, 5e-4])
    q = pin.integrate(robot.model, Q0, x[:2])
    kin = robot.kinematics(q, x[2:])
    np.testing.assert_allclose(kin.task.state - lp.x_task0, lp.c @ x, atol=1e-7)


def test_step_matrices_reproduce_the_controller_code(plants) -> None:
    """Propagating z with the monodromy matrix equals running L1AdaptiveController."""
    lp, design = plants[5.0], paper_design()
    mats = step_matrices(lp, design, K_PD, "pd")
    ad, bd = _zoh(lp.a_tau, lp.b_tau, DT)
    w_x, w_u = lp.effort_map()
    ctrl = L1AdaptiveController(design)
    ctrl.reset(np.zeros(4))
    x = np.array([1e-3, 0.02, 0.05, -0.1])
    z = np.concatenate([x, np.zeros(mats[0].shape[0] - 4)])
    psi = monodromy(mats)
    for _ in range(3):
        for _ in range(design.steps_per_adaptation):
            meas = lp.c @ x
            u = ctrl.compute(meas, -K_PD @ meas).u
            ctrl.commit(u)
            x = ad @ x + bd @ (w_x @ x + w_u @ u)
        z = psi @ z
        state = np.concatenate([x, ctrl.x_hat, ctrl.filter_state, ctrl.sigma])
        np.testing.assert_allclose(z, state, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("mass", [5.0, 10.0])
@pytest.mark.parametrize(("design", "drive"), [(None, None), ("paper", "pd"), ("paper", "kg")])
def test_closed_loop_stable_on_paper_plants(plants, mass, design, drive) -> None:
    res = analyze(plants[mass], paper_design() if design else None, K_PD, drive)
    assert res.stable
    assert res.spectral_radius > 0.85  # not trivially stable: slow A_m / PD poles remain
    assert np.all(res.continuous_eigenvalues.real < 0.0)


def test_l1_alone_keeps_the_reference_dynamics_of_a_m(plants) -> None:
    """The slowest poles of L1 alone are A_m's -0.7 +- 0.714j (the slow transient)."""
    res = analyze(plants[5.0], paper_design(), K_PD, "kg")
    np.testing.assert_allclose(res.continuous_eigenvalues[0].real, -0.7, atol=0.05)
    np.testing.assert_allclose(abs(res.continuous_eigenvalues[0].imag), 0.714, atol=0.05)


def test_delay_margins_and_the_price_of_adaptation(plants) -> None:
    pd = delay_margin(plants[5.0], None, K_PD, None)
    l1pd = delay_margin(plants[5.0], paper_design(), K_PD, "pd")
    ff = delay_margin(plants[5.0], paper_design(), K_PD, "pd+kg")
    assert 0.040 <= pd.margin <= 0.060  # design notes: about 50 ms
    assert 0.015 <= l1pd.margin <= 0.025  # design notes: about 20 ms
    assert ff.margin == l1pd.margin  # K_g r is constant: same deviation dynamics
    assert l1pd.margin < pd.margin
    assert pd.spectral_radii[-1] >= 1.0 > pd.spectral_radii[-2]
    report = design_report(paper_design(), K_PD, "pd", plants[5.0])
    assert report.get("closed_loop_eigenvalues").passed
    assert report.get("delay_margin").value == pytest.approx(l1pd.margin)
    assert "sufficient" in report.verdict() and "stable" in report.verdict()


def _hold(controller, delay: int, steps: int, pd_offset: bool) -> np.ndarray:
    """Distance [m] of the EE from the rest point per step, holding it with an effort delay.

    The PD alone droops by K_p^-1 u*; its command is shifted by that amount so that it
    rests at the linearization point, as the L1 laws do by themselves.
    """
    robot, model = planar_arm(), planar_arm()
    plant = Plant(robot, Q0)
    alloc = JacobianTranspose()
    kin = model.kinematics(Q0, np.zeros(2))
    rest = kin.task.position.copy()
    target = rest.copy()
    if pd_offset:
        lp = linearize(model, Q0)
        target = target + np.linalg.solve(K_PD[:, 0::2], lp.u_eq)
    ref = Reference(target, np.zeros(2))
    controller.reset(kin.task.state)
    pipe = deque([np.zeros(2)] * delay)
    err = np.full(steps, np.inf)
    for k in range(steps):
        s = plant.state
        kin = model.kinematics(s.q, s.v)
        cmd = controller.command(kin.task.state, ref)
        res = alloc.allocate(cmd.force, kin)
        controller.observe_applied(res.applied_force)  # the command: no delay known
        pipe.append(res.tau)
        plant.step(pipe.popleft(), DT)
        err[k] = np.linalg.norm(kin.task.position - rest)
        if not np.isfinite(err[k]) or err[k] > 0.5:
            break
    return err


@pytest.mark.parametrize("name", ["l1pd", "pd"])
def test_linear_delay_margin_predicts_the_nonlinear_simulation(plants, name) -> None:
    design = paper_design() if name == "l1pd" else None
    drive = "pd" if name == "l1pd" else None
    margin = delay_margin(plants[5.0], design, K_PD, drive)
    first = margin.first_unstable
    assert first is not None

    def make():
        return L1Cartesian(paper_design(), K_PD, "pd") if name == "l1pd" else CartesianPD(K_PD)

    steps = 3000
    below = _hold(make(), first - 4, steps, pd_offset=name == "pd")
    above = _hold(make(), first + 4, steps, pd_offset=name == "pd")
    # below the margin: the oscillation decays (the linear loop predicts at least
    # e^-1 per second for PD at first - 4 and much faster for L1 + PD) ...
    assert np.all(np.isfinite(below))
    early, late = np.ptp(below[1000:1500]), np.ptp(below[2500:3000])
    assert late < 0.5 * early
    # ... above it, the error grows until the arm leaves the workspace
    assert not np.all(np.isfinite(above)) or np.ptp(above[-500:]) > 0.05


def test_per_axis_pd_places_each_axis_gains_on_its_own_state_pair() -> None:
    from wbc.task_space import per_axis_pd

    np.testing.assert_array_equal(per_axis_pd(1000.0, 100.0, axes=2),
                                  [[1000, 100, 0, 0], [0, 0, 1000, 100]])
    k_pd = per_axis_pd(4.0, 0.5, np.array([60.0, 2.0, 9.0]))  # masses, inertias
    assert k_pd.shape == (3, 6)
    x = np.array([1.0, 0.0, 0.0, 2.0, 3.0, 0.0])  # e_1 = 1, edot_2 = 2, e_3 = 3
    np.testing.assert_allclose(k_pd @ x, [60 * 4.0, 2 * 0.5 * 2.0, 9 * 4.0 * 3.0])
    with pytest.raises(ValueError, match="number of axes"):
        per_axis_pd(1000.0, 100.0)

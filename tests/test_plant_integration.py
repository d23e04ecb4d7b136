"""The plant integrator is at least as accurate as semi-implicit Euler at 10 kHz."""

from __future__ import annotations

import numpy as np

from robots.planar_arm import PlanarArmParams, configuration, planar_arm
from robots.plant import Plant
from wbc import CartesianPD, JacobianTranspose, Reference

from .conftest import K_PD

DT = 1e-3


def _closed_loop(integrator: str, substeps: int, seconds: float = 1.5) -> np.ndarray:
    """PD holding a point under a 15 N, 3 Hz base push; returns q(t) at the control rate."""
    params = PlanarArmParams(object_mass=10.0)
    plant = Plant(planar_arm(params), configuration(0.0, np.pi / 6), integrator=integrator,
                  substeps=substeps, push=lambda t: np.array([15.0 * np.sin(6 * np.pi * t), 0, 0]))
    ctrl_robot = planar_arm(PlanarArmParams())
    pd, alloc = CartesianPD(K_PD), JacobianTranspose()
    target = Reference(np.array([0.35, 0.18]), np.zeros(2))
    out = []
    for _ in range(int(seconds / DT)):
        kin = ctrl_robot.kinematics(plant.state.q, plant.state.v)
        tau = alloc.allocate(pd.command(kin.task.state, target).force, kin).tau
        plant.step(tau, DT)
        out.append(np.concatenate([plant.state.q, plant.state.v]))
    return np.array(out)


def test_default_integrator_beats_semi_implicit_euler_at_10khz():
    reference = _closed_loop("rk4", substeps=100)  # 100 kHz
    default = _closed_loop("rk4", substeps=2)  # what scenarios use: 2 kHz RK4
    euler = _closed_loop("semi_implicit_euler", substeps=10)  # 10 kHz
    err_default = np.max(np.abs(default - reference))
    err_euler = np.max(np.abs(euler - reference))
    assert err_default < err_euler
    assert err_default < 1e-9  # measured 3e-12 (m, rad, m/s, rad/s)
    assert err_euler > 1e-5  # measured 4.5e-4: the comparison is not vacuous

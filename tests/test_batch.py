"""The batched path computes what the per-case path computes.

* the closed-form planar dynamics and tip kinematics against Pinocchio;
* B L1 loops stepped as arrays against B independent controllers;
* :func:`simulate_batch` against :func:`simulate` over a mixed grid (masses, gravity,
  pushes with a step, noise, sensor and actuator delays, dropout, effort limits that bind,
  a diverging case, all four controllers, both filters, both integrators);
* ``l1wbc sweep`` rows with and without batching over a grid that mixes batchable rows
  with a QP row that is not.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest

from l1.batch import L1Batch
from l1.controller import L1AdaptiveController
from l1.design import cartesian_design
from robots.planar_arm import PlanarArmParams, planar_arm
from robots.planar_arm_batch import PlanarArmBatch
from scenarios.batch import batch_key, batch_reason, simulate_batch
from scenarios.build import load_scenario
from scenarios.runner import simulate
from scenarios.sweep.engine import BatchTask, pending_tasks, plan, run_sweep
from scenarios.sweep.spec import parse_sweep
from scenarios.sweep.store import read_results

RNG = np.random.default_rng(7)


def _random_params(n: int) -> list[PlanarArmParams]:
    return [PlanarArmParams(base_mass=RNG.uniform(0.5, 3.0), arm_mass=RNG.uniform(0.1, 2.0),
                            arm_length=RNG.uniform(0.1, 1.0), arm_com_ratio=RNG.uniform(0.1, 1.0),
                            object_mass=RNG.uniform(0.5, 30.0), gravity=RNG.uniform(1.0, 20.0))
            for _ in range(n)]


def test_closed_form_dynamics_and_tip_match_pinocchio() -> None:
    params = _random_params(25)
    batch = PlanarArmBatch(params)
    q, v = RNG.normal(size=(25, 2)), RNG.normal(size=(25, 2)) * 3.0
    tau, push = RNG.normal(size=(25, 2)) * 20.0, RNG.normal(size=25) * 10.0
    acc = batch.acceleration(q, v, tau, push)
    position, velocity, jacobian = batch.tip(q, v)
    for i, p in enumerate(params):
        robot = planar_arm(p)
        forces = pin.StdVec_Force()
        for _ in range(robot.model.njoints):
            forces.append(pin.Force.Zero())
        forces[robot.base_joint_id] = pin.Force(np.array([push[i], 0.0, 0.0]), np.zeros(3))
        expected = pin.aba(robot.model, robot.data, q[i], v[i], tau[i], forces)
        np.testing.assert_allclose(acc[i], expected, rtol=1e-12, atol=1e-12)
        kin = robot.kinematics(q[i], v[i])
        np.testing.assert_allclose(position[i], kin.position("ee"), atol=1e-14)
        np.testing.assert_allclose(velocity[i], kin.task.velocity, atol=1e-13)
        np.testing.assert_allclose(jacobian[i], kin.task.jacobian, atol=1e-14)


def test_l1_batch_steps_like_independent_controllers() -> None:
    designs = [cartesian_design(m, axes=2) for m in (2.0, 5.0, 9.0)]
    batch = L1Batch(designs)
    singles = [L1AdaptiveController(d) for d in designs]
    x0 = RNG.normal(size=(3, 4))
    batch.reset(x0)
    for single, x in zip(singles, x0, strict=True):
        single.reset(x)
    for _ in range(60):
        x, drive, applied = RNG.normal(size=(3, 4)), RNG.normal(size=(3, 2)), None
        u = batch.compute(x, drive)
        applied = u + RNG.normal(size=(3, 2))
        batch.commit(applied)
        for j, single in enumerate(singles):
            step = single.compute(x[j], drive[j])
            single.commit(applied[j])
            np.testing.assert_allclose(u[j], step.u, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(batch.sigma[j], step.sigma, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(batch.x_hat[j], single.x_hat, rtol=1e-12, atol=1e-12)


BASE = {"duration": 1.5, "command.t_start": 0.2, "command.t_end": 0.8}


def _scenario(changes: dict, name: str = "paper-fig4"):
    return load_scenario(name, [f"{k}={json.dumps(v)}" for k, v in (BASE | changes).items()])


def _grid(extra: dict | None = None) -> list:
    changes = [
        {},
        {"plant.object_mass": 12.0, "plant.gravity": 9.0},
        {"disturbance.amplitude": 30.0, "disturbance.frequency": 2.0,
         "disturbance.step_amplitude": 15.0, "disturbance.step_time": 0.5},
        {"noise.position_std": 5e-4, "noise.velocity_std": 1e-3, "noise.seed": 4},
        {"faults.sensor_delay_steps": 7, "faults.actuator_delay_steps": 12},
        {"faults.dropout_probability": 0.3, "faults.seed": 9},
        {"plant.effort_limit": [40.0, 15.0]},
        {"faults.actuator_delay_steps": 120},  # diverges
        {"controller.expected_mass": 8.0, "initial.theta_deg": 10.0, "command.delta": [0.1, 0.0]},
    ]
    return [_scenario(c | (extra or {})) for c in changes]


@pytest.mark.parametrize("controller", ["pd", "l1", "l1pd", "l1pd_ff"])
def test_simulate_batch_equals_simulate_over_a_mixed_grid(controller: str) -> None:
    grid = _grid()
    logs = simulate_batch(grid, controller)
    statuses = []
    for s, log in zip(grid, logs, strict=True):
        ref = simulate(s, controller)
        statuses.append(ref.status)
        assert (log.status, log.message) == (ref.status, ref.message)
        assert set(log.arrays) == set(ref.arrays) and log.meta == ref.meta
        for name, expected in ref.arrays.items():
            scale = 1.0 + np.abs(expected).max(initial=0.0)
            np.testing.assert_allclose(log.arrays[name], expected, rtol=0,
                                       atol=1e-9 * scale, err_msg=f"{s.name} {name}")
    if controller != "l1":  # the grid exercises both outcomes
        assert "diverged" in statuses and "ok" in statuses


@pytest.mark.parametrize("changes", [{"controller.l1.filter": "second_order"},
                                     {"plant.integrator": "semi_implicit_euler",
                                      "plant.substeps": 4}])
def test_simulate_batch_other_filter_and_integrator(changes: dict) -> None:
    grid = _grid(changes)[:4]
    for s, log in zip(grid, simulate_batch(grid, "l1pd"), strict=True):
        ref = simulate(s, "l1pd")
        for name in ("q", "v", "u", "sigma"):
            scale = 1.0 + np.abs(ref.arrays[name]).max()
            np.testing.assert_allclose(log.arrays[name], ref.arrays[name], rtol=0,
                                       atol=1e-9 * scale)


def test_what_does_not_batch_says_why() -> None:
    s = load_scenario("paper-fig4")
    assert batch_reason(s, "l1pd") == ""
    assert "allocator 'qp_force'" in batch_reason(s, "l1pd@qp_force")
    assert "robot kind" in batch_reason(load_scenario("z1-rail-reach"), "l1pd")
    assert batch_key(s, "pd") != batch_key(_scenario({"duration": 2.0}), "pd")
    with pytest.raises(ValueError, match="cannot batch"):
        simulate_batch([s], "l1pd@qp_force")


SWEEP = {
    "name": "mixed", "base": "paper-fig4", "controllers": ["pd", "l1pd", "l1pd@qp_force"],
    "set": {"duration": 1.0, "disturbance.frequency": 1.5, "command.t_start": 0.1,
            "command.t_end": 0.5},
    "axis": [{"key": "plant.object_mass", "values": [2.5, 10.0, 20.0]},
             {"key": "faults.actuator_delay_steps", "values": [0, 15, 150]},
             {"key": "disturbance.amplitude", "values": [0.0, 25.0]}],
}


def test_sweep_rows_are_the_same_batched_and_per_case(tmp_path) -> None:
    sweep = parse_sweep(SWEEP)
    units = plan(pending_tasks(sweep, set()), workers=2)
    batches = [u for u in units if isinstance(u, BatchTask)]
    assert len(batches) == 2 and sum(len(b.tasks) for b in batches) == 2 * 18
    assert all(u.controller == "l1pd@qp_force" for u in units if not isinstance(u, BatchTask))
    run_sweep(sweep, tmp_path / "batched", workers=2, progress=False)
    run_sweep(sweep, tmp_path / "per_case", workers=2, progress=False, batch=False)
    key = ["case_id", "controller"]
    batched = read_results(tmp_path / "batched").sort_values(key).reset_index(drop=True)
    per_case = read_results(tmp_path / "per_case").sort_values(key).reset_index(drop=True)
    assert len(batched) == 54 and set(batched["status"]) == {"ok", "diverged"}
    timing = [c for c in batched.columns if c == "wall_time_s" or c.startswith("qp_solve_us")]
    pd.testing.assert_frame_equal(batched.drop(columns=timing), per_case.drop(columns=timing),
                                  check_exact=False, rtol=1e-9, atol=1e-9)


def test_a_failing_batch_falls_back_to_its_rows() -> None:
    sweep = parse_sweep(SWEEP)
    tasks = [t for t in pending_tasks(sweep, set()) if t.controller == "pd"][:3]
    broken = BatchTask(tuple(dataclasses.replace(t, scenario=dataclasses.replace(
        t.scenario, duration=float("nan"))) if i == 1 else t for i, t in enumerate(tasks)))
    rows = broken.run()
    assert [r["case_id"] for r in rows] == [t.case_id for t in tasks]
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]

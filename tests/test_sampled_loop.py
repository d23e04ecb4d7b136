"""The run's own closed loop linearized numerically about its hold (scenarios.sampled_loop):
it agrees with the paper robot's closed form, its Jacobian predicts the nonlinear loop,
and ``l1wbc run`` refuses a fixed-base robot whose loop it finds unstable (the UR5 with
the URDF scenarios' gains) or a standing quadruped's (the B1 + Z1 with a tool gain far
too high), with ``--allow-unstable`` to run it anyway; ``l1wbc check``
prints the numbers. Through the installed ``l1wbc`` from another folder where a user
would type it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from scenarios import checks
from scenarios.build import load_scenario
from scenarios.sampled_loop import LoopMap, hold, linearize_loop
from tests.cli_helpers import installed, untuned_arm

UR5 = ("ur_description/urdf/ur5_robot.urdf", "wrist_3_link")
SO100 = ("so_arm_description/urdf/so100.urdf", "jaw")


def _arm(folder: Path, robot: tuple[str, str]) -> Path:
    return untuned_arm(folder, *robot)


@pytest.mark.parametrize("scenario", ["paper-fig4", "paper-fig5"])
def test_the_paper_robot_matches_its_closed_form(scenario: str) -> None:
    """On the paper's robot the numerical loop (its plant's RK4, the L1 controller and
    ``jt`` stepped) and the closed form (l1.closed_loop: ZOH of the plant linearized at the
    start) give the same spectral radius and least-damped pole; the closed form linearizes
    at the start pose, the numerical one at the hold 1-2 mm away, hence 2e-4, not 1e-9."""
    s = load_scenario(scenario, [])
    closed = checks.controller_reports(s, ["l1pd"])["l1pd"].get("closed_loop_eigenvalues")
    numeric = linearize_loop(s, "l1pd")
    assert numeric.residual < 1e-9 and numeric.solver_ticks == 0
    assert numeric.spectral_radius == pytest.approx(closed.value, abs=2e-4)
    pole = numeric.least_damped
    expected = complex(closed.detail.split("pole ")[1].split(" ")[0])
    assert abs(pole.real) == pytest.approx(abs(expected.real), rel=1e-2)
    assert abs(pole.imag) == pytest.approx(abs(expected.imag), rel=1e-2)


def test_qp_allocators_with_no_bound_active_are_the_same_loop_as_jt() -> None:
    """On the Panda's hold no limit binds, so ``qp_force`` (its optimum proved by the exact
    shortcut on every differenced tick, no iterative solve) is J^T F plus the same
    null-space posture as ``jt``: the same loop, radius and pole to 1e-6."""
    s = load_scenario("panda-reach", [])
    jt, qp = linearize_loop(s, "l1pd@jt"), linearize_loop(s, "l1pd@qp_force")
    assert jt.solver_ticks == 0 and qp.solver_ticks == 0
    assert qp.spectral_radius == pytest.approx(jt.spectral_radius, abs=1e-6)
    assert abs(qp.least_damped - jt.least_damped) < 1e-4 * abs(jt.least_damped)


def test_the_jacobian_predicts_the_nonlinear_loop(tmp_path: Path) -> None:
    """20 periods of the UR5's real loop from the hold plus a small deviation depart from
    its 20 periods from the hold by the linearization's Psi^20 times it, to 1e-3 of its
    size; along the dominant mode it grows (radius 1.04 > 1, as the run's limit cycle
    shows) by that eigenvalue's modulus each period."""
    s = load_scenario(str(_arm(tmp_path, UR5)), [])
    loop = LoopMap(s, "l1pd")
    z, residual = hold(loop)
    assert residual < 1e-8
    psi = loop.jacobian(z)
    eig, vectors = np.linalg.eig(psi)
    top = int(np.argmax(np.abs(eig)))
    assert np.abs(eig[top]) > 1.02
    delta = 1e-5 * np.real(vectors[:, top]) / np.abs(vectors[:, top]).max()
    nonlinear, held, linear = z + delta, z.copy(), delta.copy()
    for _ in range(20):  # (against the loop from z* itself: z* holds to 1e-10 a period)
        nonlinear, held = loop(nonlinear), loop(held)
        linear = psi @ linear
    error = np.abs((nonlinear - held) - linear).max()
    assert error < 1e-3 * np.abs(linear).max()
    # the nonlinear deviation's part along the dominant mode grew by |lambda|^20 (> 2)
    coefficients = np.linalg.solve(vectors, nonlinear - held)
    start = np.linalg.solve(vectors, delta)
    growth = abs(coefficients[top] / start[top])
    assert growth == pytest.approx(np.abs(eig[top]) ** 20, rel=1e-3) and growth > 2.0


def test_run_refuses_an_unstable_arm_and_runs_it_when_allowed(tmp_path: Path) -> None:
    """The UR5 with k = 150 and m_hat = 1 kg: refused before the run (exit 2, one line
    naming the gains and the expected mass, no output folder); with --allow-unstable it
    runs and ends on its effort limit; the SO-100 with the same gains runs unasked."""
    path = _arm(tmp_path, UR5)
    refused = installed("run", str(path), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert refused.returncode == 2
    line = refused.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    for needle in ("controllers[0] = 'l1pd'", "unstable about its hold", "controller.l1.k = 150",
                   "controller.expected_mass = 1 kg", "--allow-unstable"):
        assert needle in line
    assert not (tmp_path / "out").exists()
    allowed = installed("run", str(path), "--out", str(tmp_path / "out"), "--allow-unstable",
                        cwd=tmp_path)
    assert allowed.returncode == 0, allowed.stderr
    checked = json.loads((tmp_path / "out" / "checks.json").read_text())["l1pd"]
    loop = next(c for c in checked["checks"] if c["name"] == "closed_loop_eigenvalues")
    assert not loop["passed"] and loop["value"] == pytest.approx(1.042, abs=0.01)
    other = tmp_path / "so100"
    other.mkdir()
    ran = installed("run", str(_arm(other, SO100)), "--out", str(other / "out"), cwd=other)
    assert ran.returncode == 0, ran.stderr


def test_run_refuses_an_unstable_standing_quadruped_and_runs_it_when_allowed(
        tmp_path: Path) -> None:
    """The standing B1 + Z1 with the tool's L1 gain at 3000 (the scenario's is 150): its
    loop on the contact plant with the feet held has spectral radius 1.91 over 10 ms, so
    the run is refused before it starts (exit 2, naming the gain); allowed, it runs and
    its checks.json carries both loops (pd's, stable, 0.9923 over 1 ms)."""
    run = ["run", "b1z1-reach", "--controller", "pd", "--controller", "l1pd", "--set",
           "controller.l1.k=3000", "--set", "duration=0.3", "--set", "command.t_start=0.1",
           "--set", "command.t_end=0.3", "--out", str(tmp_path / "out")]
    refused = installed(*run, cwd=tmp_path)
    assert refused.returncode == 2
    line = refused.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    for needle in ("--controller[1] = 'l1pd'", "unstable about its hold",
                   "controller.l1.k = 3000", "spectral radius 1.9"):
        assert needle in line
    assert not (tmp_path / "out").exists()
    allowed = installed(*run, "--allow-unstable", cwd=tmp_path)
    assert allowed.returncode in (0, 1), allowed.stderr
    checked = json.loads((tmp_path / "out" / "checks.json").read_text())
    loops = {name: next(c for c in report["checks"] if c["name"] == "closed_loop_eigenvalues")
             for name, report in checked.items()}
    assert loops["pd"]["passed"] and loops["pd"]["value"] == pytest.approx(0.9923, abs=1e-4)
    assert not loops["l1pd"]["passed"]
    assert loops["l1pd"]["value"] == pytest.approx(1.9085, abs=1e-3)


def test_check_prints_the_loop_of_a_urdf_arm(tmp_path: Path) -> None:
    """``l1wbc check`` on a fixed-base URDF robot prints the spectral radius, the pole in
    Hz and the delay margin as numbers (no n/a): the Panda's l1pd about its hold."""
    result = installed("check", "panda-reach", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    block = result.stdout.split("[l1pd]")[1]
    row = next(line for line in block.splitlines() if line.startswith("closed_loop_eigen"))
    assert row.split()[1] == "pass" and 0.9 < float(row.split()[2]) < 1.0
    assert "Hz)" in row
    delay = next(line for line in block.splitlines() if line.startswith("delay_margin"))
    assert delay.split()[1] == "pass" and "ms of effort delay" in delay
    assert "n/a" not in block


def test_the_held_contacts_are_the_contact_problems_solution_while_feet_stick() -> None:
    """The ``sticking`` solve (every foot held: G lambda = -g) gives the ADMM solve's
    state after 20 ms of the B1 + Z1 standing under its controller, to 1e-7 (ADMM's
    1e-9 tolerance, integrated), with no impulse outside its cone."""
    from scenarios import models
    from scenarios.runner import make_plant

    s = load_scenario("b1z1-reach", [])
    robot = models.plant_robot(s)
    loop = LoopMap(s, "pd")
    states = {}
    for solver, held in (("sticking", True), ("admm", False)):  # the check's, the run's
        plant = make_plant(s, robot, loop.q0, held=held)
        assert plant.solver_name == solver
        loop.plant = plant
        z = loop.initial()
        for _ in range(20):
            z = loop(z)
        states[solver] = z
        if solver == "sticking":
            assert plant.cone_exits == 0
    assert np.abs(states["sticking"] - states["admm"]).max() < 1e-7


def test_a_standing_legged_robots_loop_is_linearized_on_its_contacts() -> None:
    """B1 + Z1 standing, l1pd: the full Jacobian has 8 eigenvalues of exactly 1 (each
    foot displaced along the ground stands where it was put); on the states that keep the
    feet where they stand (12 position and 12 velocity constraints fewer) the radius is
    0.959 over 10 ms, a 7.5 Hz mode; 20 periods of the real loop on the ADMM contact plant
    from the hold plus a small deviation in that subspace follow Psi^20 to 1 %."""
    from scenarios import models
    from scenarios.runner import make_plant

    s = load_scenario("b1z1-reach", [])
    loop = LoopMap(s, "l1pd")
    z, residual = hold(loop)
    assert residual < 1e-9
    psi = loop.jacobian(z)
    assert int(np.sum(np.abs(np.abs(np.linalg.eigvals(psi)) - 1.0) < 1e-6)) == 8
    reduced = loop.on_contacts(z, psi)
    assert reduced.shape == (loop.size - 24, loop.size - 24)
    eig, vectors = np.linalg.eig(reduced)
    top = int(np.argmax(np.abs(eig)))
    assert abs(eig[top]) == pytest.approx(0.9588, abs=1e-4)
    assert abs(np.log(eig[top]).imag) / (2 * np.pi * 0.01) == pytest.approx(7.50, abs=0.02)
    result = linearize_loop(s, "l1pd")
    assert result.spectral_radius == pytest.approx(abs(eig[top]), abs=1e-9)
    assert result.contacts == 4
    # the real loop: ADMM's contact problem, from the hold and from the hold + delta
    loop.plant = make_plant(s, models.plant_robot(s), loop.q0)
    basis = loop.contact_basis(z)
    delta = basis.dot(1e-5 * np.real(vectors[:, top]) / np.abs(vectors[:, top]).max())
    moved, held, linear = z + delta, z.copy(), delta.copy()
    for _ in range(20):
        moved, held = loop(moved), loop(held)
        linear = psi @ linear
    error = np.abs((moved - held) - linear).max()
    assert error < 1e-2 * np.abs(linear).max()
    assert np.abs(linear).max() < 0.6 * np.abs(delta).max()  # 0.9588^20 = 0.43


def test_a_walking_robot_has_no_hold_to_linearize(tmp_path: Path) -> None:
    """``l1wbc check`` on a trotting B1 + Z1 reports the closed-loop checks as n/a, saying
    why; on the standing one it prints the radius with its feet held."""
    walking = installed("check", "b1z1-walk", cwd=tmp_path)
    assert walking.returncode == 0, walking.stderr
    assert "periodic (a gait cycle), not a hold" in walking.stdout
    standing = installed("check", "b1z1-reach", cwd=tmp_path)
    block = standing.stdout.split("[l1pd]")[1]
    row = next(line for line in block.splitlines() if line.startswith("closed_loop_eigen"))
    assert row.split()[1] == "pass" and float(row.split()[2]) == pytest.approx(0.9588, abs=1e-4)
    assert "(its 4 feet held; on the states that keep them" in row and "(7.5 Hz)" in row

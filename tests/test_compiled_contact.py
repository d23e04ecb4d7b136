"""The compiled contact-plant step (``_l1wbc_tick.ContactStep``) gives the Python path's
numbers: step by step from the same state (random efforts, with and without a push, feet
landing, lifting and slipping, on flat, sloped and bumpy ground), over whole walking runs
through the runner, and in the plant's counters and contact log; the plant takes it only
where it runs the same problem (the ADMM solver, a free-flying root)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from robots import compiled_contact
from robots.contact_plant import ContactPlant, load_b1z1
from robots.terrain import Bumps, Slope
from scenarios.build import load_scenario
from scenarios.runner import simulate

pytestmark = pytest.mark.skipif(not compiled_contact.available(),
                                reason="the compiled contact step is not built")


def _pair(robot, **kwargs) -> tuple[ContactPlant, ContactPlant]:
    compiled = ContactPlant(robot.model, robot.contact_frames, robot.q0, **kwargs)
    python = ContactPlant(robot.model, robot.contact_frames, robot.q0, compiled_step=False,
                          **kwargs)
    assert (compiled.step_path, python.step_path) == ("compiled", "python")
    return compiled, python


GROUNDS = {
    "flat": None,
    "slope": Slope(start=-0.1, blend=0.6, pitch=0.06, roll=-0.04),
    "bumps": Bumps(start=-1.0, blend=0.5, amplitude=0.01, wavelength=0.5, seed=2,
                   extent=[-1.0, 1.0, -1.0, 1.0]),
}


@pytest.mark.parametrize(("foot_radius", "ground", "pushed"),
                         [(0.0, "flat", True), (0.04, "flat", False), (0.0, "slope", True),
                          (0.04, "bumps", True)])
def test_each_step_from_the_same_state_equals_the_python_step(foot_radius, ground, pushed):
    """From the Python path's own state and contact log at every step, under random
    efforts that make the feet slip, lift and land (and a push), on the plane and on
    shaped ground: state, impulses, the contact report (slip and lift-offs included), the
    ADMM iterations and failures agree."""
    robot = load_b1z1(foot_radius=foot_radius)
    rng = np.random.default_rng(3)
    push = np.array([40.0, -25.0, 10.0])
    compiled, python = _pair(robot, push=(lambda t: push * np.sin(9.0 * t)) if pushed else None,
                             foot_radius=foot_radius, ground=GROUNDS[ground])
    worst, lifted, slipped, iterations = 0.0, 0, 0, set()
    for _ in range(300):
        tau = rng.normal(0.0, 25.0, compiled.actuated.size)
        compiled.state, compiled._impulse = python.state, python._impulse.copy()
        compiled._log = copy.deepcopy(python._log)
        slip_before = python._log.slip.copy()
        a, b = compiled.step(tau, 5e-4), python.step(tau, 5e-4)
        for x, y in ((a.q, b.q), (a.v, b.v), (compiled._impulse, python._impulse)):
            worst = max(worst, float(np.abs(x - y).max()) / max(1.0, float(np.abs(y).max())))
        ra, rb = compiled.contact_report(), python.contact_report()
        np.testing.assert_array_equal(ra.in_contact, rb.in_contact)
        np.testing.assert_array_equal(ra.lift_off_count, rb.lift_off_count)
        np.testing.assert_allclose(ra.force, rb.force, rtol=0, atol=1e-6)
        np.testing.assert_allclose(ra.position, rb.position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ra.slip, rb.slip, rtol=0, atol=1e-12)
        assert compiled.solver_iterations == python.solver_iterations
        assert compiled.solver_failures == python.solver_failures
        lifted += int((~rb.in_contact).any())
        slipped += int((rb.slip > slip_before + 1e-7).any())
        iterations.add(python.solver_iterations)
    assert worst < 1e-10
    # the steps were not all alike: feet lifted, slid, and the solver worked
    assert lifted > 0 and slipped > 0 and len(iterations) > 2


@pytest.mark.parametrize(("scenario", "duration"),
                         [("b1z1-walk-carry", 1.2), ("b1z1-steps", 3.0)])
def test_a_walking_run_on_either_path_gives_the_same_run(monkeypatch, scenario, duration):
    """A trot with an unknown load on flat ground, and one onto a step, through the
    runner: the compiled plant's run and the Python plant's agree to 1e-8 in every logged
    state and effort."""
    s = load_scenario(scenario, [f"duration={duration}"])
    calls = {"compiled": 0, "python": 0}

    def counted(name, step):
        def wrapper(self, *args):
            calls[name] += 1
            return step(self, *args)
        return wrapper

    monkeypatch.setattr(ContactPlant, "_compiled_substep",
                        counted("compiled", ContactPlant._compiled_substep))
    monkeypatch.setattr(ContactPlant, "_substep", counted("python", ContactPlant._substep))
    compiled = simulate(s, "l1pd")
    assert calls == {"compiled": 2 * int(round(duration / 1e-3)), "python": 0}
    monkeypatch.setattr(compiled_contact, "usable", lambda model: False)
    python = simulate(s, "l1pd")
    assert calls["python"] == calls["compiled"]
    assert compiled.status == python.status == "ok"
    for name in ("q", "v", "tau"):
        a, b = getattr(compiled, name), getattr(python, name)
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-8, err_msg=name)


def test_the_plant_takes_the_compiled_step_only_for_the_same_problem():
    robot = load_b1z1()
    frames, q0 = robot.contact_frames, robot.q0
    for kwargs in ({}, {"ground": Slope(start=0.5, blend=0.2, pitch=0.1, roll=0.0)}):
        assert ContactPlant(robot.model, frames, q0, **kwargs).step_path == "compiled"
    for kwargs in ({"solver": "pgs"}, {"solver": "sticking"}, {"compiled_step": False}):
        assert ContactPlant(robot.model, frames, q0, **kwargs).step_path == "python", kwargs


def test_the_second_half_of_a_shaped_ground_step_needs_its_first_halfs_configuration():
    robot = load_b1z1()
    plant = ContactPlant(robot.model, robot.contact_frames, robot.q0, ground=GROUNDS["slope"])
    step, q = plant._compiled._step, plant.state.q
    step.centres(q)
    other = q.copy()
    other[0] += 1e-3
    n = len(robot.contact_frames)
    with pytest.raises(ValueError, match="not the configuration of the last centres"):
        step.substep_on_ground(other, plant.state.v, plant._tau, None, np.zeros(3 * n),
                               np.tile(np.eye(3).reshape(-1), n), np.zeros(3 * n), np.zeros(n))


def test_non_finite_efforts_stop_the_compiled_step_as_the_python_one():
    robot = load_b1z1()
    for plant in _pair(robot):
        tau = np.full(plant.actuated.size, np.nan)
        with pytest.raises(FloatingPointError, match="non-finite impulses at t=0"):
            plant.step(tau, 5e-4)

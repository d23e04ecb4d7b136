"""The compiled contact-plant step (``_l1wbc_tick.ContactStep``) gives the Python path's
numbers: step by step from the same state (random efforts, a push, feet landing and
lifting), over whole walking runs through the runner, and in the plant's counters; the
plant takes it only where it runs the same problem (flat ground, ADMM)."""

from __future__ import annotations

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


@pytest.mark.parametrize(("foot_radius", "ground"),
                         [(0.0, "flat"), (0.04, "flat"), (0.0, "slope"), (0.04, "bumps")])
def test_each_step_from_the_same_state_equals_the_python_step(foot_radius, ground):
    """From the Python path's own state at every step, under random efforts that make the
    feet slip, lift and land, and a push, on the plane and on shaped ground: state,
    impulses, contact report and ADMM iterations agree."""
    robot = load_b1z1(foot_radius=foot_radius)
    rng = np.random.default_rng(3)
    push = np.array([40.0, -25.0, 10.0])
    compiled, python = _pair(robot, push=lambda t: push * np.sin(9.0 * t),
                             foot_radius=foot_radius, ground=GROUNDS[ground])
    worst, lifted, iterations = 0.0, 0, set()
    for _ in range(300):
        tau = rng.normal(0.0, 25.0, compiled.actuated.size)
        compiled.state, compiled._impulse = python.state, python._impulse.copy()
        compiled._log = python._log.__class__(len(robot.contact_frames))
        compiled._log.in_contact = python._log.in_contact.copy()
        a, b = compiled.step(tau, 5e-4), python.step(tau, 5e-4)
        for x, y in ((a.q, b.q), (a.v, b.v), (compiled._impulse, python._impulse)):
            worst = max(worst, float(np.abs(x - y).max()) / max(1.0, float(np.abs(y).max())))
        ra, rb = compiled.contact_report(), python.contact_report()
        np.testing.assert_array_equal(ra.in_contact, rb.in_contact)
        np.testing.assert_allclose(ra.force, rb.force, rtol=0, atol=1e-6)
        np.testing.assert_allclose(ra.position, rb.position, rtol=0, atol=1e-12)
        assert compiled.solver_iterations == python.solver_iterations
        lifted += int((~rb.in_contact).any())
        iterations.add(python.solver_iterations)
    assert worst < 1e-10
    assert lifted > 0 and len(iterations) > 3  # the steps were not all alike


@pytest.mark.parametrize(("scenario", "duration"),
                         [("b1z1-walk-carry", 1.2), ("b1z1-steps", 3.0)])
def test_a_walking_run_on_either_path_gives_the_same_run(monkeypatch, scenario, duration):
    """A trot with an unknown load on flat ground, and one onto a step, through the
    runner: the compiled plant's run and the Python plant's agree to 1e-8 in every logged
    state and effort."""
    s = load_scenario(scenario, [f"duration={duration}"])
    compiled = simulate(s, "l1pd")
    monkeypatch.setattr(compiled_contact, "usable", lambda model: False)
    python = simulate(s, "l1pd")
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


def test_non_finite_efforts_stop_the_compiled_step_as_the_python_one():
    robot = load_b1z1()
    for plant in _pair(robot):
        tau = np.full(plant.actuated.size, np.nan)
        with pytest.raises(FloatingPointError, match="non-finite impulses at t=0"):
            plant.step(tau, 5e-4)

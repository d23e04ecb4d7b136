"""Footholds off the ground's edges (wbc.legged.footholds), and the staircase they make
climbable: the B1 + Z1 trots up three rounded 5 cm steps with every foot, where with
Raibert's blind footholds both controllers fell at the third riser."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc.legged.stepping as stepping
from robots.terrain import Slope, Steps
from scenarios.build import ground, load_scenario
from scenarios.models import controller_robot
from scenarios.runner import simulate
from wbc.legged.footholds import (
    FLATNESS_M,
    FOOTPRINT_RADIUS_M,
    SEARCH_STEP_M,
    safe_foothold,
    unevenness,
)

STEPS = Steps(start=0.8, rise=0.05, run=0.5, edge=0.05, count=3)


def test_a_plane_of_any_tilt_is_even():
    plane = Slope(start=-10.0, pitch=np.radians(20.0), roll=np.radians(-15.0), blend=1.0)
    x, y = np.meshgrid(np.linspace(-2, 2, 41), np.linspace(-2, 2, 41))
    assert unevenness(plane, x, y).max() < 1e-12


def test_unevenness_of_a_rounded_step():
    # flat treads away from the riser; uneven where the footprint reaches the edge
    # (the smoothstep from x = 0.775 to 0.825) or sits on it
    assert unevenness(STEPS, 0.6, 0.0) == 0.0
    assert unevenness(STEPS, 0.775 - FOOTPRINT_RADIUS_M - 1e-3, 0.0) == 0.0
    assert unevenness(STEPS, 0.8, 0.0) > 0.02
    assert unevenness(STEPS, 0.775 - 0.5 * FOOTPRINT_RADIUS_M, 0.0) > FLATNESS_M


@pytest.mark.parametrize("x", [0.76, 0.79, 0.80, 0.81, 0.84])
@pytest.mark.parametrize("travel", [(1.0, 0.0), (0.3, 0.1), (-1.0, 0.0)])
def test_a_touchdown_on_a_riser_moves_to_the_nearest_even_point(x, travel):
    y = 0.2
    nx, ny = safe_foothold(STEPS, x, y, *travel)
    assert unevenness(STEPS, nx, ny) <= FLATNESS_M
    u = np.array(travel) / np.linalg.norm(travel)
    shift = np.array([nx - x, ny - y])
    assert np.allclose(shift, u * (shift @ u), atol=1e-12)  # along the travel
    # no candidate nearer (every SEARCH_STEP_M) is even
    for k in range(1, int(round(abs(shift @ u) / SEARCH_STEP_M))):
        for sign in (1.0, -1.0):
            p = np.array([x, y]) + sign * k * SEARCH_STEP_M * u
            assert unevenness(STEPS, *p) > FLATNESS_M


def test_even_touchdowns_stay_and_a_tie_goes_forward():
    assert safe_foothold(STEPS, 0.5, 0.1, 1.0, 0.0) == (0.5, 0.1)
    assert safe_foothold(STEPS, 1.1, 0.1, 0.0, 0.0) == (1.1, 0.1)
    # the riser's middle: 0.72 and 0.88 are the nearest even points, 8 cm either way
    assert unevenness(STEPS, 0.72, 0.0) <= FLATNESS_M >= unevenness(STEPS, 0.88, 0.0)
    assert safe_foothold(STEPS, 0.80, 0.0, 1.0, 0.0) == pytest.approx((0.88, 0.0))
    assert safe_foothold(STEPS, 0.80, 0.0, -1.0, 0.0) == pytest.approx((0.72, 0.0))


@pytest.mark.parametrize("travel", [(0.0, 1.0), (0.0, 0.0), (0.0, 1e-12)])
def test_a_touchdown_on_a_riser_with_no_travel_across_it_moves_down_its_slope_line(travel):
    """A foot stepping along a riser (sideways, turning, in place) leaves its edge across it."""
    nx, ny = safe_foothold(STEPS, 0.81, 0.1, *travel)
    assert unevenness(STEPS, nx, ny) <= FLATNESS_M and ny == pytest.approx(0.1)
    assert nx == pytest.approx(0.88)  # up the slope first (the gradient's direction)


def test_with_no_even_candidate_the_nearest_least_uneven_one_is_taken():
    dense = Steps(start=0.6, rise=0.05, run=0.08, edge=0.05, count=10)  # no tread is even
    x = np.arange(0.7, 1.2, 0.005)
    assert unevenness(dense, x, 0 * x).min() > FLATNESS_M
    nx, ny = safe_foothold(dense, 0.93, 0.0, 1.0, 0.0)
    shifts = sorted((k * SEARCH_STEP_M for k in range(-10, 11) if k), key=lambda d: (abs(d), -d))
    values = [float(unevenness(dense, 0.93 + d, 0.0)) for d in shifts]
    nearest = next(d for d, v in zip(shifts, values, strict=True) if v <= min(values) + 1e-4)
    assert (nx, ny) == pytest.approx((0.93 + nearest, 0.0))
    assert unevenness(dense, nx, ny) < unevenness(dense, 0.93, 0.0)


@pytest.mark.parametrize("name, overrides", [
    ("b1z1-slope", ()), ("b1z1-slope", ("terrain.pitch_deg=0.0", "terrain.roll_deg=15.0")),
    ("b1z1-rough", ())])
def test_built_in_smooth_grounds_never_move_a_foothold(name, overrides):
    """The slopes (up and across) and the +-5 cm bumps are even at every point within
    0.5 m of the straight path the scenarios walk (y = 0; the feet stay within 0.3 m of
    it), at 1 cm: their runs (and the tables in the docs) are those of Raibert's
    footholds. (The slope across is a twisted surface where its roll fades in: 11 mm
    uneven 1.5 m off the path.)"""
    g = ground(load_scenario(name, list(overrides)))
    x, y = np.meshgrid(np.arange(-1.0, 4.0, 0.01), np.arange(-0.5, 0.5, 0.01))
    assert unevenness(g, x, y).max() < FLATNESS_M


STAIRS = ("terrain.count=3", "terrain.start=0.5", "duration=7.0", "command.t_end=7.0")
"""``b1z1-steps`` (0.3 m/s, 20 kg unknown load) up three steps, its risers 0.3 m (two
strides) nearer than in the scenario file, so the feet meet them as there, 1 s sooner."""


def _ground_under_the_feet(log) -> list[float]:
    """The ground's height [m] under each foot at the end of the run."""
    s = load_scenario("b1z1-steps", list(STAIRS))
    robot, g = controller_robot(s), ground(s)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, log.q[-1])
    return [float(g.height(*data.oMf[robot.model.getFrameId(frame)].translation[:2]))
            for frame in robot.contact_frames]


@pytest.mark.parametrize("controller", ["pd", "l1pd"])
def test_trots_up_three_steps_with_every_foot(controller):
    log = simulate(load_scenario("b1z1-steps", list(STAIRS)), controller)
    assert log.status == "ok", log.message
    assert log.trunk[-1, 2] - log.trunk[0, 2] > 0.13  # 15 cm climbed (PD sags ~13 mm)
    assert _ground_under_the_feet(log) == pytest.approx([0.15] * 4, abs=1e-9)  # the top
    assert np.max(log.slip[-1]) < 0.02


def test_blind_footholds_fell_on_the_same_stairs(monkeypatch):
    """The same run with the touchdown points left where Raibert puts them."""
    monkeypatch.setattr(stepping, "safe_foothold", lambda g, x, y, tx, ty: (x, y))
    log = simulate(load_scenario("b1z1-steps", list(STAIRS)), "l1pd")
    assert log.status == "fell" and 4.5 < log.t[-1] < 5.5  # at the third riser

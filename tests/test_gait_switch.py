"""Gait switches (``[[gait.switch]]``): stand -> trot -> crawl -> trot -> stand.

* the stepper: from a switch's time no foot lifts off, the swings under way land, and the
  new gait starts its cycle the tick every foot is down; the force planner's horizon sees
  no lift-off after a switch;
* a switch is refused with its key when its settings are not a gait, when it comes before
  the one it follows, or while the trunk is commanded to move over a stand;
* ``b1z1-gait-switch`` on the Pinocchio plant, for pd and l1pd: no fall and no 2 cm slip,
  each gait stands its duty factor of the time, every foot is down together between the
  gaits, the walk covers the commanded distance within 5 %, after the final stand no
  foot lifts again, and no foot's force jumps by a tenth of the weight in one tick.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from robots.errors import ConfigError
from scenarios.build import load_scenario
from scenarios.metrics import compute_metrics
from scenarios.runner import simulate
from tests.test_mpc import _Feet
from wbc.legged.gait_plan import GaitPlan, GaitSwitch
from wbc.legged.stepping import Stepper
from wbc.legged.velocity import VelocityKeyframe

NAMES = ("FL", "FR", "RL", "RR")
GROUND = {n: np.array([x, y, 0.0]) for n, (x, y) in
          zip(NAMES, [(0.35, 0.2), (0.35, -0.2), (-0.35, 0.2), (-0.35, -0.2)], strict=True)}


def _step(stepper: Stepper, kin: _Feet, t: float) -> np.ndarray:
    """One tick with the swinging feet 3 cm up (no early landing), as a real swing is."""
    stance, _ = stepper.update(kin, t, np.zeros(2), np.zeros(2))
    for name, down in zip(NAMES, stance, strict=True):
        kin.positions[name] = GROUND[name] + [0.0, 0.0, 0.0 if down else 0.03]
    return stance


def test_a_switch_lands_the_swings_then_starts_the_new_gait() -> None:
    plan = GaitPlan(kind="trot", period=0.5, duty_factor=0.5, start_time=0.0,
                    switch=[GaitSwitch(0.1, "crawl", period=1.0)])
    stepper, kin = Stepper(plan, NAMES), _Feet(dict(GROUND))
    stance = _step(stepper, kin, 0.0)
    assert list(stance) == [True, False, False, True]  # FR + RL lift off at t = 0
    horizon, _ = stepper.horizon(kin, 0.05, 10, 0.025)
    # before the switch: the trot's swings land at 0.25 s, then nobody lifts off again
    assert horizon[:, 0].all() and horizon[:, 3].all()
    assert not horizon[:7, 1].any() and horizon[8:, 1].all()
    for t in (0.1, 0.2, 0.245):  # settling: FL + RR stay down although the trot says lift
        stance = _step(stepper, kin, t)
        assert list(stance) == [True, False, False, True]
    stance = _step(stepper, kin, 0.25)  # FR + RL land: the crawl starts
    assert stepper.switches_done == [(0.1, 0.25, "crawl")]
    assert stepper.origin == 0.25 and stepper.schedule.duty_factor == 0.75
    # the crawl's first lift-off at its phase 0 is FL (offset 0: phase 0 < 0.75 stands)...
    crawl = stepper.schedule
    assert list(stance) == list(crawl.in_stance(0.0))


def test_a_switch_to_a_stand_keeps_every_foot_down() -> None:
    plan = GaitPlan(kind="trot", period=0.5, start_time=0.0, switch=[GaitSwitch(0.3, "stand")])
    stepper, kin = Stepper(plan, NAMES), _Feet(dict(GROUND))
    for t in np.arange(0.0, 1.5, 0.005):
        stance = _step(stepper, kin, float(t))
    assert stance.all() and not stepper.walking
    assert stepper.switches_done == [(0.3, 0.5, "stand")]  # FL + RR swung from 0.25 to 0.5
    horizon, _ = stepper.horizon(kin, 1.5, 10, 0.025)
    assert horizon.all()


@pytest.mark.parametrize(("plan", "key"), [
    (GaitPlan(kind="trot", switch=[GaitSwitch(1.0, "gallop")]), "gait.switch[0].kind"),
    (GaitPlan(kind="trot", start_time=0.5, switch=[GaitSwitch(0.4, "crawl")]),
     "gait.switch[0].time"),
    (GaitPlan(kind="trot", switch=[GaitSwitch(1.0, "crawl"), GaitSwitch(1.0, "trot")]),
     "gait.switch[1].time"),
    (GaitPlan(kind="trot", switch=[GaitSwitch(1.0, "crawl", duty_factor=0.6)]),
     "gait.switch[0].duty_factor"),
    (GaitPlan(kind="trot", switch=[GaitSwitch(1.0, "trot", period=5.0)]),
     "gait.switch[0].period"),
    (GaitPlan(kind="trot", speed=0.2, switch=[GaitSwitch(2.0, "stand")]), "gait.velocity"),
    (GaitPlan(kind="trot", velocity=[VelocityKeyframe(0.5, forward=0.2),
                                     VelocityKeyframe(2.0, forward=0.1)],
              switch=[GaitSwitch(2.5, "stand")]), "gait.velocity"),
])
def test_bad_switches_are_refused_naming_the_key(plan: GaitPlan, key: str) -> None:
    with pytest.raises(ConfigError) as error:
        plan.check()
    assert error.value.key == key


def test_a_stand_that_starts_walking_later_and_a_walk_that_stops_are_accepted() -> None:
    GaitPlan(kind="stand", switch=[GaitSwitch(1.0, "trot")]).check()
    GaitPlan(kind="trot", velocity=[VelocityKeyframe(0.5, forward=0.2),
                                    VelocityKeyframe(2.0)],
             switch=[GaitSwitch(2.0, "stand"), GaitSwitch(3.0, "crawl")]).check()
    assert GaitPlan(kind="stand", switch=[GaitSwitch(1.0, "trot")]).walking


@cache
def _run(controller: str):
    log = simulate(load_scenario("b1z1-gait-switch"), controller)
    assert log.status == "ok", log.message
    return log


@pytest.mark.parametrize("controller", ["pd", "l1pd"])
def test_stand_trot_crawl_trot_stand_on_the_plant(controller: str) -> None:
    log, s = _run(controller), load_scenario("b1z1-gait-switch")
    m = compute_metrics(log)
    assert m["max_slip_mm"] < 20.0
    assert m["distance_ratio"] == pytest.approx(1.0, abs=0.05)
    t, down = log.t, log.in_contact
    trot = (t >= 1.0) & (t < 3.0)
    crawl = (t >= 3.5) & (t < 5.5)
    np.testing.assert_allclose(down[trot].mean(axis=0), s.gait.duty_factor, atol=0.06)
    np.testing.assert_allclose(down[crawl].mean(axis=0), s.gait.switch[0].duty_factor,
                               atol=0.06)
    for switch in s.gait.switch[:2]:  # every foot down together between the gaits
        window = (t >= switch.time) & (t < switch.time + 0.5)
        assert down[window].all(axis=1).any(), switch
    final = t >= s.gait.switch[-1].time + 0.4  # the last swings have landed
    assert down[final].all()
    # force ramps (gait.force_ramp): no contact switch, gait switch or MPC plan's arrival
    # moves a foot's force by a tenth of the weight in one tick (measured 4.7 %; unramped
    # 65-69 %, tests/test_force_ramps.py)
    assert s.gait.force_ramp > 0.0 and m["max_force_jump_ratio"] < 0.10

"""Force ramps at contact switches (``gait.force_ramp``): a foot's normal force is capped
at s m g, s rising over T after its touchdown and falling over the last T before its
lift-off, in the whole-body QP and in the MPC.

* the stepper's ramp on a duty-0.6 trot, now and over a planner's horizon;
* the MPC keeps each planned normal force under its cap and shares the weight in
  proportion to the caps;
* a trot or a crawl whose contact switches do not overlap by T is refused, naming the
  key; past a gait switch, the first foot to lift ramps out as in a steady gait;
* a ramped trot with an unknown 30 kg load: the largest one-tick jump of a foot's force
  drops from over half the weight to under 10 % of it (the compiled and Python ticks
  agree with caps: tests/test_native_tick.py);
* ramped, the built-in b1z1-gait-switch keeps every jump under 10 % of the weight
  (tests/test_gait_switch.py).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from robots.errors import ConfigError
from scenarios.build import load_scenario
from scenarios.metrics import compute_metrics
from scenarios.runner import simulate
from tests.test_mpc import FEET, INERTIA, MASS, _Feet, _mpc
from wbc.legged.gait_plan import GaitPlan, GaitSwitch
from wbc.legged.stepping import Stepper

NAMES = ("FL", "FR", "RL", "RR")
RAMP = 0.025


def _stepper(switch: tuple[GaitSwitch, ...] = ()) -> tuple[Stepper, _Feet]:
    """A ramped duty-0.6 trot from t = 0 (then ``switch``) on four feet that never leave
    the ground."""
    plan = GaitPlan(kind="trot", period=0.5, duty_factor=0.6, start_time=0.0,
                    force_ramp=RAMP, switch=list(switch))
    kin = _Feet({n: np.array([x, y, 0.0]) for n, (x, y) in
                 zip(NAMES, [(0.35, 0.2), (0.35, -0.2), (-0.35, 0.2), (-0.35, -0.2)],
                     strict=True)})
    return Stepper(plan, NAMES), kin


def test_the_stepper_ramps_each_foot_in_and_out():
    """FL+RR stand on phase [0, 0.6), FR+RL on [0.5, 1.1) of a 0.5 s cycle: FR+RL lift
    off at 0.05 s and (the stand-in's feet never leave the ground) land early, 80 % into
    their 0.2 s swing, at 0.21 s; FL+RR lift off at 0.3 s. Standing since before the
    start, a foot has no touchdown ramp."""
    stepper, kin = _stepper()
    ramps = {}
    for k in range(0, 301):
        t = k / 1000
        stepper.update(kin, t, np.zeros(2), np.zeros(2))
        ramps[k] = stepper.ramp(t, RAMP)
    assert ramps[0] == [1.0, 1.0, 1.0, 1.0]
    assert ramps[40] == pytest.approx([1.0, 0.4, 0.4, 1.0])  # 10 ms before lift-off
    assert ramps[100] == [1.0, 0.0, 0.0, 1.0]  # in the air
    landed = min(k for k in range(100, 300) if ramps[k][1] > 0.0) - 1  # FR+RL touch down
    assert 209 <= landed <= 212 and ramps[landed] == [1.0, 0.0, 0.0, 1.0]
    assert ramps[landed + 10] == pytest.approx([1.0, 0.4, 0.4, 1.0])  # 10 ms after
    assert ramps[295] == pytest.approx([0.2, 1.0, 1.0, 0.2])
    horizon = stepper.horizon_ramp(0.3, 10, 0.025, RAMP)
    assert horizon[0] == pytest.approx(stepper.ramp(0.3, RAMP))
    assert horizon[1].tolist() == [0.0, 1.0, 1.0, 0.0]  # FL+RR in the air at 0.325 s


def test_after_a_switch_the_first_foot_to_lift_ramps_out_first():
    """The trot (FR+RL landed early at 0.21 s) switches to a crawl (duty 0.8, 1 s) at
    0.3 s, the instant FL+RR would lift off: every foot is down, so the crawl starts then.
    The overlap its ramps need ((0.8 - 0.75) x 1 s >= T, checked) puts its first lift-off,
    RL's, 50 ms later, and RL ramps its force out over the T before it, in the stepper and
    over the planner's horizon: the switch needs no rule of its own."""
    stepper, kin = _stepper((GaitSwitch(time=0.3, kind="crawl", period=1.0,
                                        duty_factor=0.8),))
    ramps, stances = {}, {}
    for k in range(0, 361):
        t = k / 1000
        stances[k] = stepper.update(kin, t, np.zeros(2), np.zeros(2))[0].tolist()
        ramps[k] = stepper.ramp(t, RAMP)
        if k == 330:
            horizon = stepper.horizon_ramp(t, 3, 0.005, RAMP)
    assert stepper.switches_done == [(0.3, 0.3, "crawl")]
    assert ramps[299] == [1.0, 1.0, 1.0, 1.0]  # (FL+RR: no lift-off past the switch)
    assert ramps[340] == pytest.approx([1.0, 1.0, 0.4, 1.0])  # 10 ms before RL lifts
    np.testing.assert_allclose(horizon[:, 2], [0.8, 0.6, 0.4])
    np.testing.assert_allclose(horizon[:, [0, 1, 3]], 1.0)
    assert all(stances[k] == [True] * 4 for k in range(300, 350))
    assert stances[350] == [True, True, False, True] and ramps[350][2] == 0.0


def test_a_gait_whose_switches_do_not_overlap_long_enough_is_refused():
    with pytest.raises(ConfigError, match="gait.force_ramp"):
        GaitPlan(kind="trot", duty_factor=0.5, force_ramp=RAMP).check()
    with pytest.raises(ConfigError, match="gait.force_ramp"):
        GaitPlan(kind="trot", duty_factor=0.6, force_ramp=0.5).check()
    GaitPlan(kind="trot", duty_factor=0.6, force_ramp=RAMP).check()
    with pytest.raises(ConfigError, match="gait.force_ramp = 0.025: .* crawl"):
        GaitPlan(kind="crawl", force_ramp=RAMP).check()  # (duty 0.75: no overlap)
    with pytest.raises(ConfigError, match=r"gait.switch\[0\]"):
        GaitPlan(kind="trot", duty_factor=0.6, force_ramp=RAMP,
                 switch=[GaitSwitch(time=1.0, kind="crawl", period=1.0)]).check()
    GaitPlan(kind="crawl", duty_factor=0.8, period=1.0, force_ramp=RAMP).check()


def test_the_mpc_keeps_its_normal_forces_under_the_caps():
    mpc = _mpc()
    n = mpc.settings.horizon
    x0 = np.zeros(12)
    x0[5] = 0.48
    caps = np.full((n, 4), 1e4)
    caps[:, 0] = np.linspace(0.0, 300.0, n)  # FL ramping in
    plan = mpc.plan(x0, np.tile(x0, (n, 1)), np.tile(FEET, (n, 1, 1)),
                    np.ones((n, 4), bool), MASS, INERTIA, caps=caps)
    assert plan.success, plan.status
    assert (plan.forces[:, 0, 2] <= caps[:, 0] + 1e-6).all()
    assert plan.forces[0, 0, 2] == pytest.approx(0.0, abs=1e-6)
    nominal = mpc._nominal(np.ones((n, 4), bool), MASS, None, caps).reshape(n, 4, 3)
    np.testing.assert_allclose(nominal[..., 2].sum(axis=1), MASS * 9.81)
    np.testing.assert_allclose(nominal[-1, 0, 2] / nominal[-1, 1, 2], 300.0 / 1e4)


@cache
def _jump(*overrides: str) -> float:
    s = load_scenario("b1z1-walk-carry", ["duration=2.0", "command.t_end=2.0",
                                          "command.delta=[0.45, 0.0, 0.0]", *overrides])
    log = simulate(s, "l1pd")
    assert log.status == "ok", log.message
    return compute_metrics(log)["max_force_jump_ratio"]


def test_ramps_take_the_jump_out_of_contact_switches():
    assert _jump() > 0.5
    # measured 8.3 %: the speed command's step at 0.5 s; every contact switch and plan
    # arrival after it stays under 3.1 %
    assert _jump("gait.duty_factor=0.6", f"gait.force_ramp={RAMP}") < 0.10

"""Velocity commands, turning and shoves while walking, B1 + Z1 on the Pinocchio plant.

On shortened runs of the built-in scenarios, for pd and l1pd alike:

* ``b1z1-turn``: turning in place at 0.5 rad/s, the heading follows the command within
  5 % and the trunk stays on its (in-place) path, no fall, no 2 cm slip;
* ``b1z1-walk-fast``: ramping up to 1.0 m/s with an unknown 20 kg on the trunk, the trunk
  walks the commanded distance within 5 % on its path; with L1 on the trunk its height
  error is at least 3x below the trunk PD's, and the tool's L1 holds the tool closer than
  PD;
* ``b1z1-walk-push``: shoved sideways with 100 N for 0.2 s while trotting at 0.5 m/s with
  20 kg, both get back on the path (within 5 cm by the run's end);
* the push search brackets l1pd's largest recovered shove between a recovered trial and a
  failed one at most its resolution above, and the bisection itself is checked against a
  known threshold.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from scenarios.build import load_scenario
from scenarios.metrics import compute_metrics
from scenarios.push_limit import PushTrial, push_limit
from scenarios.runner import simulate

SLIP_LIMIT_MM = 20.0


@cache
def _metrics(name: str, controller: str, *overrides: str) -> dict:
    log = simulate(load_scenario(name, list(overrides)), controller)
    assert log.status == "ok", log.message
    return compute_metrics(log)


def _tool_rms(metrics: dict) -> float:
    return metrics["rms_error_mm"]


@pytest.mark.parametrize("controller", ["pd", "l1pd"])
def test_turning_in_place_follows_the_commanded_heading(controller: str) -> None:
    m = _metrics("b1z1-turn", controller, "duration=2.5")
    turn = m["commanded_turn_deg"]
    assert turn == pytest.approx(math.degrees(0.125 + 0.75), abs=0.1)  # ramp, 1.5 s at 0.5
    assert abs(m["heading_error_deg"]) < 0.05 * turn
    assert m["max_path_error_mm"] < 30.0  # stepping in place stays in place
    assert m["max_slip_mm"] < SLIP_LIMIT_MM


@pytest.mark.parametrize("controller", ["pd", "l1pd"])
def test_trotting_up_to_one_metre_per_second_with_an_unknown_load(controller: str) -> None:
    m = _metrics("b1z1-walk-fast", controller, "duration=3.5")
    assert m["commanded_distance_m"] == pytest.approx(2.0, abs=0.01)  # 1 m ramping, 1 at 1
    assert m["distance_ratio"] == pytest.approx(1.0, abs=0.05)
    assert abs(m["heading_error_deg"]) < 2.0
    assert m["final_path_error_mm"] < 50.0
    assert m["max_slip_mm"] < SLIP_LIMIT_MM


def test_l1_holds_trunk_and_tool_at_one_metre_per_second() -> None:
    pd, l1pd = (_metrics("b1z1-walk-fast", c, "duration=3.5") for c in ("pd", "l1pd"))
    assert l1pd["trunk_height_rms_mm"] * 3.0 < pd["trunk_height_rms_mm"]
    assert _tool_rms(l1pd) * 2.0 < _tool_rms(pd)


@pytest.mark.parametrize("controller", ["pd", "l1pd"])
def test_a_sideways_shove_while_trotting_is_recovered(controller: str) -> None:
    m = _metrics("b1z1-walk-push", controller, "duration=4.5")
    assert m["max_path_error_mm"] > 20.0  # the shove did push the trunk off its path
    assert m["final_path_error_mm"] < 50.0
    assert m["max_slip_mm"] < SLIP_LIMIT_MM


def test_the_push_search_brackets_the_largest_recovered_shove() -> None:
    s = load_scenario("b1z1-walk-push", ["duration=4.0"])
    limit = push_limit(s, "l1pd", high=400.0, resolution=100.0)
    assert limit.largest_recovered is not None and limit.largest_recovered >= 100.0
    assert limit.smallest_failed is not None
    assert 0.0 < limit.smallest_failed - limit.largest_recovered <= 100.0
    by_force = {trial.force: trial for trial in limit.trials}
    assert by_force[limit.largest_recovered].recovered
    assert not by_force[limit.smallest_failed].recovered


def test_the_bisection_finds_a_known_threshold() -> None:
    """With a monotone oracle that recovers below 137 N: the bracket is the threshold's,
    one trial per halving, and a scenario that recovers from ``high`` stops at once."""
    s = load_scenario("b1z1-walk-push")
    calls: list[float] = []

    def oracle(threshold: float):
        def run(_s, _controller, force: float) -> PushTrial:
            calls.append(force)
            return PushTrial(force, force < threshold, "" if force < threshold else "fell",
                             0.0, 0.0)
        return run

    limit = push_limit(s, "l1pd", high=400.0, resolution=5.0, run=oracle(137.0))
    assert limit.largest_recovered < 137.0 <= limit.smallest_failed
    assert limit.smallest_failed - limit.largest_recovered <= 5.0
    assert calls[:2] == [400.0, 0.0] and len(calls) == 2 + math.ceil(np.log2(400.0 / 5.0))
    strong = push_limit(s, "l1pd", high=400.0, resolution=5.0, run=oracle(1e9))
    assert strong.largest_recovered == 400.0 and strong.smallest_failed is None
    weak = push_limit(s, "l1pd", high=400.0, resolution=5.0, run=oracle(-1.0))
    assert weak.largest_recovered is None and weak.smallest_failed == 0.0


@pytest.mark.parametrize(("args", "needle"), [
    (["b1z1-walk", "--high", "100"], "disturbance.pulse_duration"),
    (["b1z1-walk-push", "--set", "disturbance.pulse_time=5.9"], "disturbance.pulse_time"),
    (["b1z1-walk-push", "--high", "50", "--resolution", "60"], "--resolution"),
    (["b1z1-walk-push", "--set", "gait.velocity=[]", "--set", "gait.kind='stand'",
      "--set", "command.follow_path=false"], "gait.kind"),
])
def test_push_limit_refuses_what_it_cannot_search(tmp_path, args: list[str],
                                                  needle: str) -> None:
    """Bad input: one line naming the key, exit 2, before any run (from another folder)."""
    from tests.cli_helpers import l1wbc, one_error_line

    one_error_line(l1wbc("push-limit", *args, cwd=tmp_path), needle)
    assert not any(tmp_path.iterdir())

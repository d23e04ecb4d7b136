"""Walking on shaped ground, B1 + Z1 on the Pinocchio plant, shortened ``b1z1-slope``
(20 deg), ``b1z1-rough`` (+-5 cm bumps) and ``b1z1-steps`` (5 cm steps) with their
unknown 20 kg trunk load, the shaped ground brought closer (from x = 0.45 m) so that a
3.5 s run reaches it.

For pd and l1pd alike: no fall, no 2 cm slip, the commanded distance within 5 %, the
heading held, the trunk's tilt on its ground-following reference within 1 deg rms, and
the climb made; with L1 on the trunk, its height error against that reference is at
least 3x below the trunk PD's.
"""

from __future__ import annotations

from functools import cache

import pytest

from scenarios.build import load_scenario
from scenarios.metrics import compute_metrics
from scenarios.runner import simulate

SHORT = ("duration=3.5", "command.t_end=3.5", "gait.speed=0.4", "terrain.start=0.45",
         "terrain.blend=0.3")


@cache
def _run(name: str, controller: str) -> tuple[dict, float]:
    """(metrics, the trunk's final height [m]) of the shortened scenario."""
    log = simulate(load_scenario(name, list(SHORT)), controller)
    assert log.status == "ok", log.message
    return compute_metrics(log), float(log.trunk[-1, 2] - log.trunk[0, 2])


@pytest.mark.parametrize("name", ["b1z1-slope", "b1z1-rough", "b1z1-steps"])
@pytest.mark.parametrize("controller", ["pd", "l1pd"])
def test_walks_onto_shaped_ground_without_a_fall_or_a_slip(name: str, controller: str):
    m, rise = _run(name, controller)
    assert m["commanded_distance_m"] == pytest.approx(1.2, abs=0.01)
    assert m["distance_ratio"] == pytest.approx(1.0, abs=0.05)
    assert abs(m["heading_error_deg"]) < 2.0
    assert m["max_slip_mm"] < 20.0
    assert m["trunk_orientation_rms_deg"] < 1.0
    if name == "b1z1-slope":  # the trunk climbs with the ground (0.17 m by x = 1.2)
        assert rise > 0.1
    if name == "b1z1-steps":  # every foot up the first 5 cm step, the front ones up both
        assert rise > 0.05  # (measured 62 mm pd, 74 mm l1pd: the trunk PD sags 13 mm)


@pytest.mark.parametrize("name", ["b1z1-slope", "b1z1-rough", "b1z1-steps"])
def test_trunk_l1_holds_the_height_on_shaped_ground(name: str):
    pd, _ = _run(name, "pd")
    l1, _ = _run(name, "l1pd")
    assert 3.0 * l1["trunk_height_rms_mm"] < pd["trunk_height_rms_mm"]

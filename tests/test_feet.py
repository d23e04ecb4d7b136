"""Contact frames by pattern or found in the model (robots.feet): example-robot-data's four
spellings of a foot, the gaits' order, a clear error for a pattern that matches nothing,
and a run that finds the B1's feet itself equal to the run that names them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from robots.errors import ConfigError
from robots.feet import expand_contact_frames, is_pattern
from robots.urdf import example_robot_data_dir
from tests.cli_helpers import installed


def _model(path: str) -> tuple[pin.Model, object]:
    data = example_robot_data_dir()
    assert data is not None
    model = pin.buildModelFromUrdf(str(data / path), pin.JointModelFreeFlyer())
    return model, pin.neutral(model)


@pytest.mark.parametrize(("path", "entries", "feet"), [
    ("go2_description/urdf/go2.urdf", ("auto",), ("FL_foot", "FR_foot", "RL_foot", "RR_foot")),
    ("anymal_b_simple_description/robots/anymal-kinova.urdf", ("auto",),
     ("LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT")),  # not the *_ADAPTER_TO_FOOT above them
    ("hyq_description/robots/hyq_no_sensors.urdf", ("*_foot",),
     ("lf_foot", "rf_foot", "lh_foot", "rh_foot")),
    ("solo_description/robots/solo12.urdf", ("*_foot",),  # case-insensitive
     ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT")),
    ("b1_description/urdf/b1-z1.urdf", ("RR_foot", "FL_foot", "FR_foot", "RL_foot"),
     ("RR_foot", "FL_foot", "FR_foot", "RL_foot")),  # names keep the order given
])
def test_feet_are_found_in_the_gaits_order(path: str, entries: tuple[str, ...],
                                           feet: tuple[str, ...]) -> None:
    model, q = _model(path)
    assert expand_contact_frames(model, entries, q) == feet


def test_a_pattern_that_matches_nothing_names_its_entry() -> None:
    model, q = _model("go2_description/urdf/go2.urdf")
    assert is_pattern("*_toe") and is_pattern("auto") and not is_pattern("FL_foot")
    with pytest.raises(ConfigError, match=r"robot.contact_frames\[1\].*matches no frame"):
        expand_contact_frames(model, ("FL_foot", "*_toe"), q)
    with pytest.raises(ConfigError, match="'auto' must be the only entry"):
        expand_contact_frames(model, ("auto", "FL_foot"), q)


def test_a_run_that_finds_the_feet_equals_the_run_that_names_them(tmp_path: Path) -> None:
    """The same efforts, bit for bit, and the installed l1wbc takes the override."""
    from scenarios.build import load_scenario
    from scenarios.runner import simulate

    auto = 'robot.contact_frames=["auto"]'
    named = simulate(load_scenario("b1z1-reach", ["duration=0.3"]), "l1pd")
    found = simulate(load_scenario("b1z1-reach", ["duration=0.3", auto]), "l1pd")
    assert named.status == found.status == "ok"
    assert np.array_equal(named.tau, found.tau)
    check = installed("check", "b1z1-reach", "--set", auto, cwd=tmp_path)
    assert check.returncode == 0, check.stderr

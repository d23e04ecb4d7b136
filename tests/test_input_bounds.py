"""Every number a scenario takes is bounded, and robot lists are checked, before a run
(issue "Hardening": unbounded weights left ProxSuite iterating for minutes, 1e300 gains
ended in internal errors, duplicate or missing frames failed every QP tick)."""

from __future__ import annotations

import dataclasses
import types
import typing

import pytest

from robots.errors import ConfigError
from scenarios.build import load_scenario
from scenarios.config import Scenario


def float_keys(node: type = Scenario, prefix: str = "") -> list[str]:
    keys = []
    for name, hint in typing.get_type_hints(node).items():
        if dataclasses.is_dataclass(hint):
            keys += float_keys(hint, f"{prefix}{name}.")
            continue
        if typing.get_origin(hint) in (typing.Union, types.UnionType):
            hint = next(a for a in typing.get_args(hint) if a is not type(None))
        if hint is float:
            keys.append(f"{prefix}{name}")
    return keys


FLOAT_KEYS = float_keys()


def test_the_schema_has_the_float_keys_this_test_walks() -> None:
    assert {"controller.wbc.tool_weight", "gait.mpc.force_weight", "trunk.frequency",
            "controller.trunk.k", "duration"} <= set(FLOAT_KEYS)


@pytest.mark.parametrize("key", FLOAT_KEYS)
@pytest.mark.parametrize("scenario", ["paper-fig4", "b1z1-walk-carry"])
def test_a_huge_value_of_any_float_key_is_refused_naming_the_key(key: str,
                                                                 scenario: str) -> None:
    with pytest.raises(ConfigError) as caught:
        load_scenario(scenario, [f"{key}=1e300"])
    assert str(caught.value).startswith(key), str(caught.value)


@pytest.mark.parametrize("override, says", [
    ('robot.locked_joints=["joint1", "joint1"]', "robot.locked_joints[1] = 'joint1': is "
                                                "listed twice"),
    ('robot.locked_joints=["jointGripper", "joint1", "joint2", "joint3", "joint4", '
     '"joint5", "joint6"]', "1 joints to move its tool along 3 task axes"),
    ("robot.tool_offset=[1e10, 0.0, 0.0]", "robot.tool_offset[0]"),
])
def test_robot_lists_that_cannot_work_are_refused(override: str, says: str) -> None:
    with pytest.raises(ConfigError, match=None) as caught:
        load_scenario("z1-rail-reach", [override])
    assert says in str(caught.value)


@pytest.mark.parametrize("scenario, override, says", [
    ("b1z1-reach", 'robot.contact_frames=["FL_foot", "FL_foot", "RL_foot", "RR_foot"]',
     "robot.contact_frames[1] = 'FL_foot': is listed twice"),
    ("b1z1-walk-world", 'robot.contact_frames=["FL_foot", "FR_foot", "RL_foot"]',
     "a trot steps 4 feet"),
    ("b1z1-reach", "gait.speed=0.5", "gait.speed = 0.5: has no effect on kind = 'stand'"),
    ("b1z1-reach", "gait.duty_factor=0.6", "gait.duty_factor = 0.6: has no effect"),
])
def test_legged_settings_that_cannot_work_are_refused(scenario: str, override: str,
                                                      says: str) -> None:
    with pytest.raises(ConfigError) as caught:
        load_scenario(scenario, [override])
    assert says in str(caught.value)

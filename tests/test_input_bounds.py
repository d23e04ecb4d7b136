"""Every number a scenario takes is bounded, and robot lists are checked, before a run
(issue "Hardening": unbounded weights left ProxSuite iterating for minutes, 1e300 gains
ended in internal errors, duplicate or missing frames failed every QP tick)."""

from __future__ import annotations

import pytest

from robots.errors import ConfigError
from scenarios.build import load_scenario
from tests.schema_helpers import schema_leaves

FLOAT_KEYS = [key for key, (hint, _) in schema_leaves().items() if hint is float]
LIST_KEYS = [key for key, (hint, _) in schema_leaves().items()
             if hint in (list[float], list[list[float]])]
SHAPED = {  # a valid value of each optional list key, for the scenarios where it is unset
    "plant.effort_limit": {"paper-fig4": [100.0, 100.0], "b1z1-walk-carry": [100.0] * 18},
    "controller.kpd": {"paper-fig4": [[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0]],
                       "b1z1-walk-carry": [[1.0 if j // 2 == i else 0.0 for j in range(6)]
                                           for i in range(3)]},
    "controller.trunk.a_m_block": [[0.0, 1.0], [-1.0, -1.4]],
    "robot.tool_offset": [0.1, 0.0, 0.0],
    "robot.start_trunk": [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
    "robot.sole": [0.2, 0.1],
}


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
])
def test_legged_settings_that_cannot_work_are_refused(scenario: str, override: str,
                                                      says: str) -> None:
    with pytest.raises(ConfigError) as caught:
        load_scenario(scenario, [override])
    assert says in str(caught.value)


@pytest.mark.parametrize("scenario, override, says", [
    ("b1z1-walk-carry", "controller.trunk.a_m_block=[[0.0, 1.0], [1.0, 1.0]]",
     "controller.trunk.a_m_block = [[0.0, 1.0], [1.0, 1.0]]: must be Hurwitz"),
    ("z1-rail-reach", 'robot.contact_frames=["nope"]',
     "robot.contact_frames[0] = 'nope': is not a frame"),
    ("z1-rail-reach", "command.delta=[0.0, 0.0, 1.5]", "out of reach of the tool of 'z1-rail'"),
])
def test_errors_name_the_key_and_the_value_the_user_gave(scenario: str, override: str,
                                                         says: str) -> None:
    from scenarios.build import check_runnable

    with pytest.raises(ConfigError) as caught:
        check_runnable(load_scenario(scenario, [override]), ["l1pd"])
    assert says in str(caught.value), str(caught.value)


def test_sweep_plot_refuses_a_destination_that_is_not_a_png_and_one_axis_twice(
        tmp_path) -> None:
    from scenarios import cli

    spec = tmp_path / "masses.toml"
    spec.write_text('base = "paper-fig4"\ncontrollers = ["pd"]\n[set]\nduration = 0.02\n'
                    '[[axis]]\nkey = "plant.object_mass"\nvalues = [1.0, 2.0]\n')
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--workers", "1", "--out", str(out),
                     "--no-progress"]) == 0
    for png in ("plot.txt", "plot"):
        assert cli.main(["sweep-plot", str(out), "--png", str(tmp_path / png)]) == 2
        assert not (tmp_path / png).exists() and not (tmp_path / f"{png}.png").exists()
    assert cli.main(["sweep-plot", str(out), "--x", "plant.object_mass", "--y",
                     "plant.object_mass"]) == 2
    assert cli.main(["sweep-plot", str(out), "--png", str(tmp_path / "ok.png")]) == 0
    assert (tmp_path / "ok.png").stat().st_size > 1000


@pytest.mark.parametrize("scenario, override, says", [
    ("paper-fig4", "trunk.height_amplitude=0.05", "sways a legged robot's trunk"),
    ("z1-rail-reach", "trunk.roll_amplitude_deg=5.0", "sways a legged robot's trunk"),
])
def test_keys_that_would_be_ignored_are_refused(scenario: str, override: str,
                                                says: str) -> None:
    with pytest.raises(ConfigError) as caught:
        load_scenario(scenario, [override])
    assert says in str(caught.value)


def test_a_sweep_may_not_set_its_own_top_level_keys_under_set(tmp_path) -> None:
    from scenarios.sweep.spec import load_sweep

    spec = tmp_path / "s.toml"
    spec.write_text('base = "paper-fig4"\n[set]\ncontrollers = ["l1pd"]\n')
    with pytest.raises(ConfigError, match="set.controllers.*write controllers = "):
        load_sweep(str(spec))


@pytest.mark.parametrize("key", LIST_KEYS)
@pytest.mark.parametrize("scenario", ["paper-fig4", "b1z1-walk-carry"])
def test_a_huge_entry_of_any_number_list_key_is_refused_naming_the_key(key: str,
                                                                       scenario: str) -> None:
    import json

    from scenarios.validation import value_at

    value = value_at(load_scenario(scenario), key)
    if value is None:
        shaped = SHAPED[key]
        value = shaped[scenario] if isinstance(shaped, dict) else shaped
    value = json.loads(json.dumps(value))
    if isinstance(value[0], list):
        value[-1][0] = -1e300
    else:
        value[0] = 1e300
    with pytest.raises(ConfigError) as caught:
        load_scenario(scenario, [f"{key}={json.dumps(value)}"])
    assert str(caught.value).startswith(key), str(caught.value)

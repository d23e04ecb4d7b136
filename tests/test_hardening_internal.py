"""Inputs that were internal errors (exit 4, "this is a bug") are one clear message
naming the key and the value: a frame name two frames share, Pinocchio's ``universe``,
integers of thousands of digits, keys and values nested thousands deep, run logs whose
arrays disagree (issue 20, "Internal errors where a clear message belongs")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from robots.contact_plant import ContactPlant
from scenarios import models
from scenarios.build import load_scenario
from tests.cli_helpers import (
    FAST,
    forge_log,
    installed,
    one_error_line,
    snapshot,
    tree,
    written_run,
)

DIGITS = "1" * 5000
DEEP_KEY = ".".join(["a"] * 5000)


def test_a_contact_frame_whose_name_two_frames_share_resolves_to_the_link() -> None:
    """``gripperStator`` names a link and the fixed joint that carries it: the contact
    plant resolves it to the link, as the controllers do (it had raised ValueError), and
    steps. (A run standing on the gripper alone is now refused before it starts, as it
    would tip over: ``tests/test_armless.py``.)"""
    s = load_scenario("b1z1-reach")
    robot = models.plant_robot(s)
    plant = ContactPlant(robot.model, ["gripperStator"], models.initial_configuration(s))
    frame = robot.model.frames[plant.frame_ids[0]]
    assert frame.name == "gripperStator" and frame.type == pin.FrameType.BODY
    assert plant.frame_ids[0] == robot.frame_id("gripperStator")
    state = plant.step(np.zeros(robot.na), 1e-3)
    assert np.isfinite(state.q).all() and np.isfinite(state.v).all()


@pytest.mark.parametrize(("override", "needle"), [
    ('robot.locked_joints=["universe"]',
     "robot.locked_joints = 'universe': is not a joint of the URDF"),
    ('robot.locked_joints=["root_joint"]',  # a variant: the root joint l1wbc adds
     "robot.locked_joints = 'root_joint': is the root joint l1wbc mounts the URDF on"),
])
def test_locking_the_world_or_the_root_joint_is_bad_input(override: str, needle: str,
                                                          tmp_path: Path) -> None:
    for command in (["check", "z1-rail-reach"], ["run", "z1-rail-reach", *FAST]):
        one_error_line(installed(*command, "--set", override, cwd=tmp_path), needle)
    assert tree(tmp_path) == set()


@pytest.mark.parametrize(("override", "needle"), [
    (f"duration={DIGITS}", "--set duration = '11111111111"),
    (f"plant.effort_limit=[{DIGITS}]", "--set plant.effort_limit = '[1111111"),
    (f"{DEEP_KEY}=1", "--set = 'a.a.a.a."),
    ("a..b=1", "--set = 'a..b': is not a scenario key"),
    (f"duration={'1' * 400}", "duration = 1111"),  # beyond a double: OverflowError once
    ("controller.kpd=" + "[" * 3000 + "]" * 3000, "--set controller.kpd = '[[[["),
])
def test_huge_integers_and_deep_keys_in_set_are_one_message(override: str, needle: str,
                                                            tmp_path: Path) -> None:
    result = installed("run", "paper-fig4", "--controller", "pd", "--set", override,
                       "--out", "res", cwd=tmp_path)
    one_error_line(result, needle)
    assert len(result.stderr) < 600  # the value is quoted cut, not 5000 characters
    assert tree(tmp_path) == set()


@pytest.mark.parametrize(("text", "needle"), [
    (f"duration = {DIGITS}\n", "an integer has more than 4300 digits"),
    (f"{DEEP_KEY} = 1\n", "nests tables or arrays deeper than 16 levels"),
    ("[" + DEEP_KEY + "]\nb = 1\n", "nests tables or arrays deeper than 16 levels"),
    ("duration = " + "[" * 3000 + "]" * 3000 + "\n", "nest deeper than 16 levels"),
    (f"duration = {'9' * 400}\n", "duration = 9999"),
])
def test_huge_integers_and_deep_tables_in_a_file_are_one_message(text: str, needle: str,
                                                                 tmp_path: Path) -> None:
    (tmp_path / "big.toml").write_text('name = "big"\n' + text)
    before = tree(tmp_path)
    for command in ("check", "run"):
        one_error_line(installed(command, "big.toml", cwd=tmp_path), needle)
    assert tree(tmp_path) == before


def test_a_huge_integer_in_a_sweep_file_is_one_message(tmp_path: Path) -> None:
    (tmp_path / "sw.toml").write_text(f'name = "sw"\nbase = "paper-fig4"\nx = {DIGITS}\n')
    one_error_line(installed("sweep", "sw.toml", "--out", "out", cwd=tmp_path),
                   "sweep = 'sw.toml': is not valid TOML: an integer has more than 4300")
    assert tree(tmp_path) == {"sw.toml"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A folder ``l1wbc run`` wrote (b1z1-reach, pd, 0.05 s: it has contact arrays)."""
    return written_run(tmp_path_factory.mktemp("written"), "b1z1-reach")


@pytest.mark.parametrize(("change", "needle"), [
    ({"arrays": {"r": np.zeros((7, 3))}}, "its array 'r' has shape (7, 3); expected 2 "
                                          "dimension(s) and one row per tick of t (50,)"),
    ({"arrays": {"t": np.zeros((50, 2))}}, "its array 't' has shape (50, 2)"),
    ({"arrays": {"u": np.zeros((50, 2))}}, "its array 'u' has 2 columns; 3 task axes (r) "
                                           "need 3"),
    ({"arrays": {"slip": np.zeros((50, 3))}}, "its contact arrays disagree on the contacts"),
    ({"arrays": {"tau": np.array([["a"] * 18] * 50)}}, "its array 'tau' holds <U1, not "
                                                       "numbers"),
    ({"scenario": {"plant": [1, 2]}}, "its scenario 'plant' is not a table"),
    ({"meta": {"axes": ["x", "x", "q"]}}, "its task axes ['x', 'x', 'q'] are not 3 distinct"),
])
def test_plot_of_a_run_log_whose_arrays_disagree_is_one_message(change: dict, needle: str,
                                                                run_dir: Path,
                                                                tmp_path: Path) -> None:
    forge_log(run_dir, tmp_path / "res", **change)
    before = snapshot(tmp_path)
    result = installed("plot", "res", cwd=tmp_path)
    one_error_line(result, "RUN_DIR = 'res': pd.npz is not a run log written by `l1wbc run`")
    assert needle in result.stderr, result.stderr
    assert snapshot(tmp_path) == before

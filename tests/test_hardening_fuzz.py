"""Property-based fuzz of robot files and frame lists through ``l1wbc check``: any URDF
inertial and any list of frame names ends in exit 0, 1 or 2, never an internal error or a
traceback, writes nothing, and refuses exactly the unphysical inertials (class "Silently
wrong"). The schema itself is fuzzed in ``test_hardening_inputs``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robots.urdf_checks import INERTIA_TOLERANCE
from scenarios import cli
from tests.cli_helpers import tree, write_arm

FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])
NUMBER = st.one_of(st.floats(-0.05, 0.05).map(repr),
                   st.sampled_from(["nan", "inf", "-inf", "", "x", "1e400", "0", "-0"]))
MASS = st.one_of(st.floats(-5.0, 5.0).map(repr),
                 st.sampled_from(["nan", "inf", "", "kg", "0", "-1", "1e-12"]))
MARGIN = 10 * INERTIA_TOLERANCE
"""Inertials this close to the physical boundary may go either way; the rest must not."""


def _expected(mass: str, ixx: str, iyy: str, izz: str, ixy: str) -> str:
    """``"ok"``, ``"bad"`` or ``"either"`` for ``l2``'s inertial, computed here apart."""
    try:
        m, *entries = (float(x) for x in (mass, ixx, iyy, izz, ixy))
    except ValueError:
        return "bad"
    if not all(math.isfinite(x) for x in (m, *entries)) or m < 0:
        return "bad"
    xx, yy, zz, xy = entries
    moments = np.linalg.eigvalsh([[xx, xy, 0.0], [xy, yy, 0.0], [0.0, 0.0, zz]])
    if m == 0:
        return "ok" if np.abs(moments).max() < INERTIA_TOLERANCE / 10 else "either"
    slack = min(moments[0], moments[0] + moments[1] - moments[2])
    return "ok" if slack > MARGIN else "bad" if slack < -MARGIN else "either"


def _check(args: list[str], root: Path, capsys) -> tuple[int, str]:
    before = tree(root)
    code = cli.main(["check", *args])
    err = capsys.readouterr().err
    assert code in (0, 1, 2), (args, err)
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        assert err.startswith("l1wbc: error: ") and err.count("\n") == 1, err
    assert tree(root) == before  # check writes nothing
    return code, err


@FUZZ
@given(mass=MASS, ixx=NUMBER, iyy=NUMBER, izz=NUMBER, ixy=NUMBER)
def test_every_urdf_inertial_is_checked_as_physics(mass: str, ixx: str, iyy: str, izz: str,
                                                   ixy: str, tmp_path_factory, capsys) -> None:
    root = tmp_path_factory.mktemp("inertial")
    scenario = write_arm(root, urdf=str(root / "arm.urdf"), mass=mass, ixx=ixx, iyy=iyy,
                         izz=izz, ixy=ixy)
    code, err = _check([str(scenario)], root, capsys)
    expected = _expected(mass, ixx, iyy, izz, ixy)
    if expected == "bad":
        assert code == 2 and "link 'l2'" in err, (mass, ixx, iyy, izz, ixy, err)
    elif expected == "ok":
        assert code in (0, 1), (mass, ixx, iyy, izz, ixy, err)


B1Z1_FRAMES = ["FR_foot", "FL_foot", "RR_foot", "RL_foot", "trunk", "gripperStator",
               "universe", "root_joint", "link06", "FR_calf_joint", "no_such_frame", ""]
ARM_FRAMES = ["tool", "l1", "l3", "j2", "base", "universe", "jt", "nope", ""]


def _frame_override(key: str, names: list[str]) -> list[str]:
    return ["--set", f"{key}={json.dumps(names)}"]


@FUZZ
@given(contacts=st.lists(st.sampled_from(B1Z1_FRAMES), max_size=6),
       tool=st.sampled_from(B1Z1_FRAMES), locked=st.lists(st.sampled_from(B1Z1_FRAMES),
                                                          max_size=2))
def test_frame_lists_of_a_legged_robot_end_in_a_clear_answer(
        contacts: list[str], tool: str, locked: list[str], tmp_path_factory, capsys) -> None:
    root = tmp_path_factory.mktemp("legged")
    args = ["b1z1-reach", *_frame_override("robot.contact_frames", contacts),
            "--set", f"robot.tool_frame={json.dumps(tool)}",
            "--set", "robot.locked_joints={" + ", ".join(f'"{n}" = 0.0' for n in locked)
            + "}"]
    code, err = _check(args, root, capsys)
    if not contacts:  # a floating base that touches nothing would fall: refused
        assert code == 2, err


@FUZZ
@given(contacts=st.lists(st.sampled_from(ARM_FRAMES), max_size=3),
       tool=st.sampled_from(ARM_FRAMES))
def test_frame_lists_of_a_fixed_arm_end_in_a_clear_answer(
        contacts: list[str], tool: str, tmp_path_factory, capsys) -> None:
    root = tmp_path_factory.mktemp("arm")
    scenario = write_arm(root, urdf=str(root / "arm.urdf"))
    code, err = _check([str(scenario), *_frame_override("robot.contact_frames", contacts),
                        "--set", f"robot.tool_frame={json.dumps(tool)}"], root, capsys)
    if tool in ("nope", "") and not contacts:  # else a contact frame may be refused first
        assert code == 2 and "robot.tool_frame" in err, err


@pytest.mark.parametrize("tool", ["tool", "l3"])
def test_a_real_tool_frame_checks(tool: str, tmp_path: Path, capsys) -> None:
    scenario = write_arm(tmp_path, urdf=str(tmp_path / "arm.urdf"))
    code, err = _check([str(scenario), "--set", f'robot.tool_frame="{tool}"'], tmp_path,
                       capsys)
    assert code in (0, 1), err

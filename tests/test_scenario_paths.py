"""Every relative path in a scenario file resolves against that file: a URDF and an SRDF
next to the file are found from any working directory, and the ``scenario.toml`` a run
writes reruns from its own folder (the installed l1wbc, from other directories)."""

from __future__ import annotations

import shutil
from pathlib import Path

from robots.urdf import example_robot_data_dir
from tests.cli_helpers import installed

SCENARIO = """
name = "my-panda"
controllers = ["pd"]
duration = 0.1

[robot]
kind = "urdf"
urdf = "robot/my_panda.urdf"
srdf = "robot/my_panda.srdf"
keyframe = "default"
root_joint = "fixed"
tool_frame = "panda_hand_tcp"
locked_joints = ["panda_finger_joint1", "panda_finger_joint2"]

[command]
delta = [0.05, 0.0, 0.0]

[controller]
allocator = "qp_wbc"
"""


def test_robot_files_next_to_the_scenario_file_are_found_from_elsewhere(tmp_path: Path):
    data = example_robot_data_dir()
    assert data is not None
    project, elsewhere = tmp_path / "project", tmp_path / "elsewhere"
    (project / "robot").mkdir(parents=True)
    elsewhere.mkdir()
    shutil.copy(data / "panda_description/urdf/panda.urdf", project / "robot/my_panda.urdf")
    shutil.copy(data / "panda_description/srdf/panda.srdf", project / "robot/my_panda.srdf")
    (project / "my-panda.toml").write_text(SCENARIO)
    first = installed("run", "../project/my-panda.toml", "--out", "out", cwd=elsewhere)
    assert first.returncode == 0, first.stderr
    written = (elsewhere / "out" / "scenario.toml").read_text()
    assert str(project / "robot" / "my_panda.urdf") in written  # made absolute
    again = installed("run", "scenario.toml", "--out", "again", cwd=elsewhere / "out")
    assert again.returncode == 0, again.stderr
    assert (elsewhere / "out" / "again" / "metrics.json").is_file()


def test_a_missing_robot_file_still_names_its_key(tmp_path: Path) -> None:
    (tmp_path / "my-panda.toml").write_text(SCENARIO)
    result = installed("check", "my-panda.toml", cwd=tmp_path)
    assert result.returncode == 2
    assert "robot.urdf" in result.stderr and "robot/my_panda.urdf" in result.stderr

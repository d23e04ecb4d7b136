"""Every fixed-base arm that example-robot-data ships, as a new user would first try it (the
URDF, its deepest link as the tool, no pose, no gains: the untuned file of
docs/robots.md), through the installed ``l1wbc run`` for 3 s from another folder: it holds
(status ``ok``, no warning, under 1 mm steady over the last 2 s), or it is refused before
the run in one line naming the reason (the closed loop the check finds unstable, or a tool
singular at the start), with no output written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.cli_helpers import installed, untuned_arm

ARMS = [  # (URDF under example-robot-data's robots/, tool frame, what l1wbc run does)
    ("so_arm_description/urdf/so100.urdf", "jaw", "holds"),
    ("ur_description/urdf/ur3_robot.urdf", "wrist_3_link", "unstable about its hold"),
    ("ur_description/urdf/ur5_robot.urdf", "wrist_3_link", "unstable about its hold"),
    ("ur_description/urdf/ur10_robot.urdf", "wrist_3_link", "unstable about its hold"),
    ("z1_description/urdf/z1.urdf", "gripperMover", "unstable about its hold"),
    ("xarm_description/urdf/xarm7.urdf", "link7", "unstable about its hold"),
    ("panda_description/urdf/panda.urdf", "panda_leftfinger", "unstable about its hold"),
    ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector",
     "near a singularity at the start"),
]


@pytest.mark.parametrize("urdf, tool, outcome", ARMS,
                         ids=[Path(urdf).stem for urdf, _, _ in ARMS])
def test_each_arm_holds_or_is_refused_before_the_run(tmp_path: Path, urdf: str, tool: str,
                                                     outcome: str) -> None:
    out = tmp_path / "out"
    result = installed("run", str(untuned_arm(tmp_path, urdf, tool)), "--set",
                       "duration=3.0", "--set", "command.t_end=1.0", "--out", str(out),
                       cwd=tmp_path)
    if outcome == "holds":
        assert result.returncode == 0, result.stderr
        metrics = json.loads((out / "metrics.json").read_text())["l1pd"]
        assert metrics["status"] == "ok" and not metrics["warnings"]
        assert metrics["ss_error_norm_mm"] < 1.0  # (measured 0.26 mm over 4 s in the docs)
        return
    assert result.returncode == 2, result.stderr
    line = result.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith("l1wbc: error: ") and outcome in line
    assert not out.exists()

"""A run whose steady error is an actuator's, not the controller's, says so: the UR5 of
example-robot-data from its neutral pose drives its shoulder into the effort limit on
every cycle of a limit cycle (a warning naming the joint, ``steady_saturation``), where
the SO-100, within its limits, holds the paper's accuracy with no warning. The UR5's loop
is unstable about its hold, so ``l1wbc run`` refuses it before the run unless told
``--allow-unstable`` (tests/test_sampled_loop.py). Through the installed ``l1wbc``, from
another folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.cli_helpers import installed, untuned_arm


@pytest.mark.parametrize("urdf, tool, joint", [
    ("ur_description/urdf/ur5_robot.urdf", "wrist_3_link", "shoulder_lift_joint"),
    ("so_arm_description/urdf/so100.urdf", "jaw", None),
])
def test_an_actuator_on_its_limit_in_the_steady_window_is_reported(
        tmp_path: Path, urdf: str, tool: str, joint: str | None) -> None:
    out = tmp_path / "out"
    result = installed("run", str(untuned_arm(tmp_path, urdf, tool)), "--out", str(out),
                       *(["--allow-unstable"] if joint else []), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())["l1pd"]
    said = [w for w in metrics["warnings"] if "on its effort limit" in w]
    if joint is None:
        assert said == [] and metrics["steady_saturation"] == 0.0
        assert metrics["ss_error_norm_mm"] < 1.0
    else:
        assert metrics["steady_saturation"] > 0.2 and metrics["ss_error_norm_mm"] > 20.0
        assert len(said) == 1 and said[0].startswith(f"{joint} is on its effort limit")
        assert said[0] in result.stderr

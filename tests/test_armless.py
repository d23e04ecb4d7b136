"""A quadruped without an arm (the ``go2`` preset): the tool task sits on its trunk, the
legs carry it, and an unknown load on the trunk is what L1 + PD removes and PD alone
sags under, by the laws the arm robots follow."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from scenarios import models
from scenarios.build import allocator, kpd, load_scenario
from scenarios.preflight import support_margin
from scenarios.runner import simulate
from tests.cli_helpers import installed, one_error_line

SHORT = ["--set", "command.t_start=0.3", "--set", "command.t_end=0.8",
         "--set", "duration=3.0"]
"""The stand with its ramp early: the steady window [1.0, 3.0] s starts at the ramp's end."""


def test_a_tool_on_the_trunk_is_carried_by_the_whole_robot() -> None:
    """The paper's mapping moves the free flyer's 6 coordinates (the legs held), and the
    trunk task keeps only its orientation rows, so it cannot pull against the tool."""
    s = load_scenario("go2-stand-load")
    robot = models.controller_robot(s)
    assert robot.tool_on_trunk and robot.contact_frames[0] == "FL_foot"
    assert robot.manipulator.tolist() == [0, 1, 2, 3, 4, 5]
    assert not models.controller_robot(load_scenario("b1z1-reach")).tool_on_trunk
    alloc = allocator(s, controller="l1pd")
    alloc.reset(robot)
    weight = alloc._tick_structure().trunk_weight  # what both tick paths solve with
    assert weight[:3].tolist() == [0.0, 0.0, 0.0] and (weight[3:] > 0.0).all()
    # the L1 design's nominal mass is the mass F moves: the whole model, load included
    assert models.l1_design_mass(s) == pytest.approx(
        pin.computeTotalMass(robot.model)) == pytest.approx(18.585, abs=1e-3)


def test_the_installed_l1wbc_stands_the_go2_and_the_laws_hold(tmp_path: Path) -> None:
    """From another folder: PD's steady sag is the plant's weight over k_p (the trunk
    carries the robot, 21.1 kg with the load: 25.9 mm at k_p = 8000 N/m); L1 + PD's is
    A_m's residual (m_hat / k_p) p_z, 0.71 mm, the law of the arm robots; the feet hold."""
    out = tmp_path / "out"
    result = installed("run", "go2-stand-load", *SHORT, "--out", str(out), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    s = load_scenario("go2-stand-load")
    weight = pin.computeTotalMass(models.plant_robot(s).model) * s.plant.gravity
    kp = s.controller.kpd[2][4]
    pd, l1pd = metrics["pd"], metrics["l1pd"]
    assert pd["status"] == l1pd["status"] == "ok"
    assert pd["ss_error_mm"][2] == pytest.approx(1e3 * weight / kp, rel=0.02)
    held_z = models.initial_configuration(s)[2] + s.command.delta[2]
    residual = 1e3 * models.l1_design_mass(s) / kp * held_z
    assert abs(l1pd["ss_error_mm"][2]) == pytest.approx(residual, rel=0.05)
    assert l1pd["ss_error_norm_mm"] < 1.0 < 20.0 < pd["ss_error_norm_mm"]
    for m in (pd, l1pd):
        assert m["friction_violations"] == 0 and m["lift_offs"] == 0
        assert m["max_slip_mm"] < 0.1 and m["qp_failures"] == 0


def test_the_go2_trots_with_its_unknown_load() -> None:
    """The first 1.5 s of the trot: both stay up with no QP failure, L1 + PD tracks the
    moving trunk reference at a fifth of PD's error."""
    errors = {}
    for controller in ("pd", "l1pd"):
        log = simulate(load_scenario("go2-trot", ["duration=1.5"]), controller)
        assert log.status == "ok", log.message
        walking = log.t >= 1.0  # after the first steps
        error = np.linalg.norm(log.X[walking][:, 0::2] - log.r[walking], axis=1)
        errors[controller] = float(np.sqrt(np.mean(error ** 2)))
    assert errors["l1pd"] < 6e-3 and errors["l1pd"] < 0.2 * errors["pd"], errors


@pytest.mark.parametrize("setting, key", [
    ("controller.trunk.adaptive=true", "controller.trunk.adaptive"),
    ("trunk.height_amplitude=0.02", "trunk.height_amplitude"),
])
def test_a_second_loop_on_the_trunks_height_is_refused(tmp_path: Path, setting: str,
                                                        key: str) -> None:
    result = installed("check", "go2-stand-load", "--set", setting, cwd=tmp_path)
    one_error_line(result, f"{key} = ")
    assert "robot.tool_frame = 'base' is on the trunk" in result.stderr


QUADRUPEDS = [  # example-robot-data's quadrupeds without an arm, and their trunk link
    ("a1_description/urdf/a1.urdf", "base"),
    ("go1_description/urdf/go1.urdf", "base"),
    ("laikago_description/urdf/laikago.urdf", "trunk"),
    ("hyq_description/robots/hyq_no_sensors.urdf", "base_link"),
    ("anymal_b_simple_description/robots/anymal.urdf", "base"),
    ("b1_description/urdf/b1.urdf", "base"),
]


def _stand_file(folder: Path, urdf: str, trunk: str) -> Path:
    """A user's scenario file for a quadruped of example-robot-data: no gains, no pose."""
    path = folder / "stand.toml"
    path.write_text(f'''name = "stand"
controllers = ["l1pd"]
duration = 1.5

[robot]
kind = "urdf"
urdf = "{urdf}"
root_joint = "free_flyer"
tool_frame = "{trunk}"
contact_frames = ["auto"]

[plant]
object_mass = 3.0

[command]
delta = [0.0, 0.0, 0.02]
t_start = 0.2
t_end = 0.6

[controller]
expected_mass = 1.5
allocator = "qp_wbc"
''')
    return path


@pytest.mark.parametrize("urdf, trunk", QUADRUPEDS, ids=[u.split("_")[0] for u, _ in QUADRUPEDS])
def test_any_quadruped_stands_with_an_unknown_load_untuned(tmp_path: Path, urdf: str,
                                                           trunk: str) -> None:
    """15-88 kg, four makers: with only the keys above (standing pose by inverse
    kinematics, feet found by name, the default gains scaled by the mass they move) L1 + PD
    raises the trunk 2 cm with a 3 kg load it expects at 1.5 kg and holds it at A_m's
    residual, (m_hat / k_p) p_z = p_z / 200 with these gains (1.40-2.76 mm), to 2 %
    (0.4 % measured)."""
    s = load_scenario(str(_stand_file(tmp_path, urdf, trunk)))
    assert models.controller_robot(s).tool_on_trunk
    log = simulate(s, "l1pd")
    assert log.status == "ok", log.message
    held = log.t >= 1.2
    error = log.X[held][:, 4] - log.r[held][:, 2]  # along z
    residual = models.l1_design_mass(s) / kpd(s, 3)[2, 4] * log.r[-1, 2]
    assert residual == pytest.approx(log.r[-1, 2] / 200.0)
    assert -error.mean() == pytest.approx(residual, rel=0.02), (urdf, error.mean(), residual)
    assert np.ptp(error) < 0.1 * residual  # settled


def test_a_quadruped_with_a_broken_inertia_is_refused_before_the_run(tmp_path: Path) -> None:
    """ANYmal C's camera link breaks the triangle inequality: one line naming the link."""
    path = _stand_file(tmp_path, "anymal_c_simple_description/urdf/anymal.urdf", "base")
    result = installed("check", str(path), cwd=tmp_path)
    one_error_line(result, "robot.urdf = ")
    assert "depth_camera_front_camera" in result.stderr and "triangle" in result.stderr


def test_a_least_foot_force_above_the_weights_share_is_refused(tmp_path: Path) -> None:
    """Solo 12 (2.8 kg) with a 0.3 kg load it expects: the default 10 N a foot would make
    its feet push with 40 N against its 27.5 N weight, so the QP pushed its trunk up and the
    run diverged. Refused before the run, naming the key, the weight and a value that
    works; with that value L1 + PD holds its trunk 2 cm up at A_m's residual (2 %)."""
    path = _stand_file(tmp_path, "solo_description/robots/solo12.urdf", "base_link")
    path.write_text(path.read_text().replace("object_mass = 3.0", "object_mass = 0.3")
                    .replace("expected_mass = 1.5", "expected_mass = 0.3"))
    result = installed("check", str(path), cwd=tmp_path)
    one_error_line(result, "controller.wbc.min_normal_force = 10.0: ")
    assert "at least 40 N, more than its 27.5 N weight" in result.stderr
    assert "(e.g. 1.7 N, a quarter of it)" in result.stderr
    s = load_scenario(str(path), ["controller.wbc.min_normal_force=1.7"])
    log = simulate(s, "l1pd")
    assert log.status == "ok", log.message
    held = log.t >= 1.2
    error = log.X[held][:, 4] - log.r[held][:, 2]
    residual = models.l1_design_mass(s) / kpd(s, 3)[2, 4] * log.r[-1, 2]
    assert -error.mean() == pytest.approx(residual, rel=0.02)


TALOS = '''name = "talos-reach"
controllers = ["l1pd"]
duration = 2.0

[robot]
kind = "urdf"
urdf = "talos_data/robots/talos_reduced.urdf"
srdf = "talos_data/srdf/talos.srdf"
keyframe = "half_sitting"
root_joint = "free_flyer"
tool_frame = "arm_right_7_link"
contact_frames = ["left_sole_link", "right_sole_link"]

[command]
delta = [0.05, 0.0, 0.05]
t_start = 0.5
t_end = 1.5

[controller]
expected_mass = 1.0
allocator = "qp_wbc"
'''


def test_a_humanoid_on_two_soles_is_refused_at_once(tmp_path: Path) -> None:
    """Talos on its two soles as point contacts stands on a line and would tip about it:
    refused before anything runs (it took a 3.7 min closed-loop check to refuse it as
    "no hold ... change the gains"), one line naming the key and why."""
    path = tmp_path / "talos.toml"
    path.write_text(TALOS)
    result = installed("run", str(path), "--out", str(tmp_path / "out"), cwd=tmp_path)
    one_error_line(result, "robot.contact_frames = ['left_sole_link', 'right_sole_link']: ")
    assert "are 2 point feet, which span no polygon" in result.stderr
    assert not (tmp_path / "out").exists()


def test_two_feet_of_a_quadruped_are_refused(tmp_path: Path) -> None:
    """A Go2 given only its front feet: no polygon to stand over, refused by ``check``."""
    path = _stand_file(tmp_path, "go2_description/urdf/go2.urdf", "base")
    path.write_text(path.read_text().replace('contact_frames = ["auto"]',
                                             'contact_frames = ["FL_foot", "FR_foot"]'))
    result = installed("check", str(path), cwd=tmp_path)
    one_error_line(result, "robot.contact_frames = ['FL_foot', 'FR_foot']: ")
    assert "would tip over" in result.stderr


def test_the_support_margin_is_the_distance_to_the_nearest_edge() -> None:
    """A 0.4 x 0.2 m rectangle of feet: 0.1 m inside at its centre, 0.05 m at 0.05 m from
    a long edge, -0.03 m 0.03 m beyond a short one; a triangle's inscribed centre is its
    inradius inside."""
    feet = np.array([[0.2, 0.1], [-0.2, 0.1], [-0.2, -0.1], [0.2, -0.1]])
    assert support_margin(feet, np.zeros(2)) == pytest.approx(0.1)
    assert support_margin(feet, np.array([0.0, 0.05])) == pytest.approx(0.05)
    assert support_margin(feet, np.array([0.23, 0.0])) == pytest.approx(-0.03)
    triangle = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0]])  # sides 3, 4, 5: inradius 1
    assert support_margin(triangle, np.array([1.0, 1.0])) == pytest.approx(1.0)

"""Flat soles (``robot.sole``): a humanoid stands on its two soles' eight corners.

The corners are frames of the model at the sole's size; the QP holds each sole as one
rigid body (6 motion rows, not its corners' 12 dependent ones); the held contact plant
takes the least-norm impulses of its singular Delassus matrix; and Talos, its tool on its
trunk, stands with the laws the quadrupeds follow."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from robots.soles import corner_names
from scenarios import models
from scenarios.build import allocator, kpd, load_scenario
from scenarios.runner import make_plant, simulate
from tests.cli_helpers import installed, one_error_line

TALOS_FILE = Path(__file__).parent / "data" / "talos-stand.toml"
"""Talos on 0.2 x 0.1 m soles, its tool on its trunk, a 3 kg load expected at 1.5 kg, the
trunk raised 2 cm (the quadrupeds' untuned file, with soles and the grippers locked:
half_sitting puts them on their limit, and the joint-limit bound then sends every tick to
the QP)."""
TALOS = TALOS_FILE.read_text()


def _talos(folder: Path, text: str = TALOS) -> Path:
    path = folder / "talos.toml"
    path.write_text(text)
    return path


def test_the_corners_stand_at_the_soles_size(tmp_path: Path) -> None:
    """Eight corner frames, four per sole at (+-length / 2, +-width / 2, 0) in the sole's
    frame, on the ground at the settled start pose (the lowest at z = 0, the others within
    0.2 mm: half_sitting's soles are tilted by 0.1 deg)."""
    s = load_scenario(str(_talos(tmp_path)))
    robot = models.plant_robot(s)
    assert robot.sole_frames == ("left_sole_link", "right_sole_link")
    assert robot.contact_frames == (corner_names("left_sole_link")
                                    + corner_names("right_sole_link"))
    q0 = models.initial_configuration(s)
    kin = robot.kinematics(q0, robot.zero_v)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q0)
    for sole in robot.sole_frames:
        placement = data.oMf[robot.model.getFrameId(sole)]
        for name, (sx, sy) in zip(corner_names(sole), [(1, 1), (1, -1), (-1, 1), (-1, -1)],
                                  strict=True):
            expected = placement.act(np.array([0.1 * sx, 0.05 * sy, 0.0]))
            assert np.allclose(kin.position(name), expected, atol=1e-12)
    heights = [kin.position(name)[2] for name in robot.contact_frames]
    assert min(heights) == pytest.approx(0.0, abs=1e-12) and max(heights) < 2e-4


def test_a_sole_holds_its_corners_as_one_rigid_body(tmp_path: Path) -> None:
    """The corners' Jacobians are rows of the sole's rigid motion, J_i = [I, -[r_i]x] J_sole
    (so their 12 rows per sole have rank 6 and eight point contacts' motion rows would
    leave the KKT matrix singular); the QP's motion rows are the sole's 6, of full rank."""
    s = load_scenario(str(_talos(tmp_path)))
    robot = models.controller_robot(s)
    q0 = models.initial_configuration(s)
    rng = np.random.default_rng(3)
    kin = robot.kinematics(q0, 0.3 * rng.standard_normal(robot.model.nv))
    alloc = allocator(s, controller="pd")
    alloc.reset(robot)
    contacts = alloc._form.contacts
    assert [c.name for c in contacts] == ["left_sole_link", "right_sole_link"]
    rows = []
    for sole in contacts:
        j_sole = kin.spatial_jacobian(sole.frame)
        assert np.array_equal(sole.motion_jacobian(kin), j_sole)
        centre = kin.position(sole.frame)
        for k, corner in enumerate(sole.corners):
            r = kin.position(corner) - centre
            generator = np.hstack([np.eye(3), -pin.skew(r)])
            assert np.allclose(sole.jacobian(kin)[3 * k:3 * k + 3], generator @ j_sole,
                               atol=1e-12)
        assert np.linalg.matrix_rank(sole.jacobian(kin)) == 6
        rows.append(sole.motion_jacobian(kin))
    assert np.linalg.matrix_rank(np.vstack(rows)) == 12
    structure = alloc._tick_structure()
    assert structure.force_dims == (12, 12) and structure.motion_dims == (6, 6)


def test_the_held_plant_lands_every_corner_and_holds_it(tmp_path: Path) -> None:
    """The closed-loop check's plant, every corner held: from half_sitting (its soles
    tilted by 0.1 deg, corners up to 0.2 mm above the ground) the least-norm impulses of the
    singular Delassus matrix close every gap at once (a plane's gaps are a rigid motion),
    then hold the corners still, every impulse finite."""
    s = load_scenario(str(_talos(tmp_path)))
    robot = models.plant_robot(s)
    q0 = models.initial_configuration(s)
    plant = make_plant(s, robot, q0, held=True)
    gravity = pin.rnea(robot.model, robot.model.createData(), q0, robot.zero_v,
                       robot.zero_v)
    for _ in range(3):
        plant.step(gravity[6:], s.controller.control_period)
    kin = robot.kinematics(plant.state.q, plant.state.v)
    for name in robot.contact_frames:
        assert abs(kin.position(name)[2]) < 1e-8
        assert np.linalg.norm(kin.velocity(name)) < 1e-5  # (J at q_next, not q)
    assert np.isfinite(plant.contact_report().force).all()


@pytest.mark.parametrize("plant", ["pinocchio", "mujoco"])
def test_talos_stands_on_its_soles_with_the_quadrupeds_laws(tmp_path: Path, caplog,
                                                            plant: str) -> None:
    """On both contact plants: PD's steady sag is the plant's weight over k_p (93.3 kg on
    k_p = 200 m_hat), L1 + PD's A_m's residual (m_hat / k_p) p_z, as on the quadrupeds,
    both to 2 %; every corner carries its share, nothing slips; no tick leaves the
    compiled path."""
    s = load_scenario(str(_talos(tmp_path)), [f"plant.contact_model={plant}"])
    weight = pin.computeTotalMass(models.plant_robot(s).model) * s.plant.gravity
    kp = kpd(s, 3)[2, 4]
    held_z = models.initial_configuration(s)[2] + s.command.delta[2]
    expected = {"pd": weight / kp, "l1pd": models.l1_design_mass(s) / kp * held_z}
    with caplog.at_level("WARNING", logger="wbc.wholebody.allocator"):
        for controller, sag in expected.items():
            log = simulate(s, controller)
            assert log.status == "ok", log.message
            held = log.t >= 1.2
            error = log.X[held][:, 4] - log.r[held][:, 2]  # along z
            assert -error.mean() == pytest.approx(sag, rel=0.02), (controller, error.mean())
            assert np.ptp(error) < 0.02 * sag  # settled
            normal = log.contact_normal_force[held]
            assert (normal > 0.5 * weight / 8 / 2).all()  # every corner loaded
            assert log.slip.max() < 1e-4
    assert not [r for r in caplog.records if "Python path" in r.getMessage()]


@pytest.mark.parametrize("change, key, says", [
    (('sole = [0.2, 0.1]', 'sole = [0.2, 0.0]'), "robot.sole[1] = 0.0: ", "must lie in"),
    (('sole = [0.2, 0.1]', 'sole = [0.2]'), "robot.sole = [0.2]: ", "[length, width]"),
    (('contact_frames = ["left_sole_link", "right_sole_link"]\n', ''),
     "robot.sole = [0.2, 0.1]: ", "give those frames"),
    (('[controller]', '[gait]\nkind = "trot"\n\n[controller]'), "gait.kind = 'trot': ",
     "soles"),
])
def test_sole_settings_that_cannot_work_are_refused(tmp_path: Path, change: tuple[str, str],
                                                    key: str, says: str) -> None:
    path = _talos(tmp_path, TALOS.replace(*change))
    result = installed("check", str(path), cwd=tmp_path)
    one_error_line(result, key)
    assert says in result.stderr


def test_mujoco_puts_a_body_at_every_corner() -> None:
    """MuJoCo knows the URDF's links only: each corner is a massless body welded to its
    sole's link at the corner's offset, at the Pinocchio frame's world position (here the
    B1 + Z1's feet given 1 mm soles, 16 corners: its foot frames are not level)."""
    from robots.mujoco_plant import MujocoContactPlant

    s = load_scenario("b1z1-reach", ["robot.sole=[0.001, 0.001]", "plant.contact_model=mujoco"])
    robot = models.plant_robot(s)
    assert len(robot.contact_frames) == 16
    q0 = models.initial_configuration(s)
    plant = make_plant(s, robot, q0)
    assert isinstance(plant, MujocoContactPlant)
    kin = robot.kinematics(q0, robot.zero_v)
    expected = np.array([kin.position(name) for name in robot.contact_frames])
    assert np.allclose(plant.foot_positions(), expected, atol=1e-9)
    masses = [plant.mj_model.body(name).mass[0] for name in robot.contact_frames]
    assert max(masses) < 1e-8  # (only the 0.1 mm sphere's, at MuJoCo's default density)


def test_soles_on_a_preset_without_feet_are_refused(tmp_path: Path) -> None:
    """The Panda preset stands on no contact frames: a sole for them is refused, naming the
    key (it was left unused), through the installed ``l1wbc`` from another folder."""
    result = installed("check", "panda-reach", "--set", "robot.sole=[0.2, 0.1]",
                       cwd=tmp_path)
    one_error_line(result, "robot.sole = [0.2, 0.1]: ")
    assert "give those frames" in result.stderr

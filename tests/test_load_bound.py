"""The heaviest load a stance carries (wbc/legged/load_bound.py): each leg's vertical
capacity puts its limiting joint exactly on its limit and no other leg joint beyond, by
Pinocchio's RNEA with the foot's force as an external force (an independent computation
of g - J^T f); the bound is linear in the stance feet; ``l1wbc check`` prints it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from scenarios import models
from scenarios.build import load_scenario
from scenarios.metrics import compute_metrics
from scenarios.runner import simulate
from tests.cli_helpers import installed
from wbc.legged.load_bound import leg_capacity, load_bound


def _static_torques(robot, q: np.ndarray, foot: str, force: float) -> np.ndarray:
    """tau at rest with the ground pushing ``foot`` up by ``force`` [N]: RNEA with that
    external force (world, at the foot) on the foot's joint."""
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, q)
    frame = model.frames[robot.frame_id(foot)]
    f_world = np.array([0.0, 0.0, force])
    p = data.oMf[robot.frame_id(foot)].translation
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    fext[frame.parentJoint] = data.oMi[frame.parentJoint].actInv(
        pin.Force(f_world, np.cross(p, f_world)))
    zero = np.zeros(model.nv)
    return pin.rnea(model, data, q, zero, zero, fext)


@pytest.mark.parametrize("scenario", ["b1z1-reach", "anymal-kinova-reach", "go2-stand-load"])
def test_a_legs_capacity_puts_its_limiting_joint_on_its_limit(scenario: str) -> None:
    s = load_scenario(scenario)
    robot, q = models.controller_robot(s), models.initial_configuration(s)
    limit = np.full(robot.model.nv, np.inf)
    limit[robot.actuated] = robot.effort_limit
    for foot in robot.contact_frames:
        leg = leg_capacity(robot, q, foot)
        assert leg.force > 0.0
        chain = [robot.model.idx_vs[j] for j in robot.model.supports[
            robot.model.frames[robot.frame_id(foot)].parentJoint][1:]
            if robot.model.idx_vs[j] >= 6]
        tau = _static_torques(robot, q, foot, leg.force)
        joint_row = robot.model.idx_vs[robot.model.getJointId(leg.joint)]
        assert tau[joint_row] == pytest.approx(leg.joint_torque, abs=1e-9)
        assert abs(tau[joint_row]) == pytest.approx(limit[joint_row], abs=1e-9)
        assert (np.abs(tau[chain]) <= limit[chain] + 1e-9).all()
        beyond = _static_torques(robot, q, foot, 1.001 * leg.force)
        assert abs(beyond[joint_row]) > limit[joint_row]


def test_the_bound_shares_the_weakest_legs_capacity_among_the_stance_feet() -> None:
    """B1 + Z1 at its stance: the calf (140 N m) limits each foot to 563 N; a trot's two
    feet carry 52 kg beyond the robot's 62 kg (both controllers fell walking with 50 kg),
    four standing feet 167 kg."""
    s = load_scenario("b1z1-reach")
    robot, q = models.controller_robot(s), models.initial_configuration(s)
    bounds = {n: load_bound(robot, q, n) for n in (2, 3, 4)}
    leg = bounds[2].limiting
    assert leg.joint.endswith("calf_joint") and abs(leg.joint_torque) == pytest.approx(140.0)
    assert leg.force == pytest.approx(563.1, abs=0.1)
    assert bounds[2].load == pytest.approx(52.4, abs=0.1)
    assert bounds[4].load - bounds[2].load == pytest.approx(2 * leg.force / 9.81, rel=1e-12)
    with pytest.raises(ValueError, match="feet_down"):
        load_bound(robot, q, 5)


def test_l1wbc_check_prints_the_load_bound_of_a_legged_robot(tmp_path: Path) -> None:
    result = installed("check", "b1z1-walk-carry", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "2 feet down: 52.4 kg beyond the model's 62.4 kg" in result.stdout
    assert "FL_calf_joint on its limit 140 N m" in result.stdout


def test_the_strongest_stance_is_the_best_height_the_legs_reach() -> None:
    """B1 + Z1: raising the trunk 105 mm over feet that stay put straightens the legs
    (extension 0.70 -> 0.85 of their length) and lifts the weakest calf's capacity from 563
    to 757 N, so three feet carry 169 kg instead of 110. No height of an independent scan
    (each solved from the start pose, 1 cm apart, legs within [0.5, 0.9] of their length)
    does better beyond the tie tolerance, and the tie is broken toward the start."""
    from robots.errors import ConfigError
    from robots.standing import leg_extension, stance_at_height
    from wbc.legged.load_bound import (
        MAX_EXTENSION,
        MIN_EXTENSION,
        STANCE_TIE,
        strongest_stance,
        weakest_leg,
    )

    s = load_scenario("b1z1-walk-carry")
    robot, q = models.controller_robot(s), models.initial_configuration(s)
    best = strongest_stance(robot, q)
    assert best.height - q[2] == pytest.approx(0.105, abs=1e-12)
    assert best.extension == pytest.approx(0.847, abs=1e-3)
    assert best.weakest.force == pytest.approx(757.0, abs=1.0)
    assert best.weakest.joint.endswith("calf_joint")
    assert load_bound(robot, best.q, 3).load == pytest.approx(169.2, abs=0.1)
    assert load_bound(robot, q, 3).load == pytest.approx(109.8, abs=0.1)
    scanned = []
    for height in np.arange(q[2] - 0.2, q[2] + 0.3, 0.01):
        try:
            moved = stance_at_height(robot, q, float(height))
        except ConfigError:
            continue
        if MIN_EXTENSION <= leg_extension(robot, moved) <= MAX_EXTENSION:
            scanned.append((float(height), weakest_leg(robot, moved).force))
    assert len(scanned) > 20
    top = max(force for _, force in scanned)
    assert best.weakest.force >= (1.0 - STANCE_TIE) * top
    better = [h for h, force in scanned if force >= (1.0 - STANCE_TIE) * top]
    assert min(abs(h - q[2]) for h in better) >= abs(best.height - q[2]) - 0.01


def test_l1wbc_check_prints_the_strongest_stance(tmp_path: Path) -> None:
    result = installed("check", "b1z1-walk-carry", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert ('strongest stance (robot.stance_height = "strongest"): trunk at 0.593 m'
            in result.stdout)
    assert "3 feet 169.2 kg" in result.stdout


STRONGEST_TROT = ('robot.stance_height="strongest"', "plant.trunk_load=60")
"""b1z1-walk-carry at the strongest stance with an unknown 60 kg load (65 % of the trot's
two-foot bound there, 92 kg; at the keyframe's stance the L1 trot fell at 50 kg)."""


def test_the_strongest_stance_trot_carries_60_kg_where_the_trunk_pd_falls() -> None:
    """The numbers locomotion.md gives: the L1 trot walks its whole 1.8 m with the trunk
    within 1.3 mm RMS of its height (no slip over 1 mm); the trunk PD falls, near 2.7 s."""
    l1 = simulate(load_scenario("b1z1-walk-carry", list(STRONGEST_TROT)), "l1pd")
    m = compute_metrics(l1)
    assert l1.status == "ok", l1.message
    assert m["distance_ratio"] == pytest.approx(1.0, abs=0.01)
    assert m["trunk_height_rms_mm"] < 2.0 and m["max_slip_mm"] < 1.0, m
    pd = simulate(load_scenario("b1z1-walk-carry", ["duration=3.5", *STRONGEST_TROT]), "pd")
    assert pd.status == "fell" and 2.0 < pd.t[-1] < 3.5, (pd.status, pd.t[-1])

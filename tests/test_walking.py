"""Stepping B1 + Z1 (locomanipulation, first working step): the gait layer inside qp_wbc.

All three trot with duty factor 0.5 (two diagonal feet down at a time), the stance forces
planned by the convex MPC (``[gait.mpc]``). Measured on the Pinocchio contact plant, with
the same gains as the standing scenarios:

* ``b1z1-walk-world``: trotting in place, both controllers stay up for the whole run, each
  foot is in stance for its duty factor of the cycle and touches down once a cycle,
  no foot slips 2 cm, and L1 + PD holds the world-fixed tool point at least 2x closer than
  PD;
* ``b1z1-walk``: trotting forward at 0.3 m/s, both controllers walk the commanded
  distance (within 5 %) without a fall or a 2 cm slip;
* ``b1z1-walk-carry`` (an unknown 30 kg load on the trunk, a 3 kg object expected 1.5 kg):
  with L1 on the trunk the trunk height error is at least 3x smaller than the trunk PD's
  and under 2 cm, and the tool error stays within 2x of its ``b1z1-walk`` value; without
  the MPC's force plan (the least-norm split at each tick) the same trot falls;
* standing with that load, the trunk loop removes the sag the trunk PD leaves;
* gait settings outside what the layer supports are refused before the run, key named.
"""

from __future__ import annotations

import subprocess
import sys
from functools import cache

import numpy as np
import pytest

from scenarios.build import load_scenario
from scenarios.log import RunLog
from scenarios.runner import simulate

SLIP_LIMIT_M = 0.02


@cache
def _run(name: str, controller: str):
    return simulate(load_scenario(name), controller)


def _tool_error(log) -> np.ndarray:
    return np.linalg.norm(log.ee[:, log.axes_index] - log.r, axis=1)


@pytest.mark.parametrize("controller", ["pd", "l1pd"])
def test_trotting_in_place_keeps_the_robot_up_and_steps_every_foot(controller: str) -> None:
    log = _run("b1z1-walk-world", controller)
    s = load_scenario("b1z1-walk-world")
    assert log.status == "ok", log.message
    assert log.t[-1] == pytest.approx(s.duration - s.controller.control_period)
    stepping = log.t >= s.gait.start_time + s.gait.period
    np.testing.assert_allclose(log.in_contact[stepping].mean(axis=0),
                               s.gait.schedule.duty_factor, atol=0.05)
    touchdowns = (~log.in_contact[:-1] & log.in_contact[1:]).sum(axis=0)
    cycles = (s.duration - s.gait.start_time) / s.gait.period
    assert (touchdowns >= cycles - 1).all()
    assert (touchdowns <= cycles + 1).all()  # once a cycle (and the start): no double touch
    assert log.slip[-1].max() < SLIP_LIMIT_M
    trunk_drift = np.linalg.norm(log.trunk[-1, :2] - log.trunk[0, :2])
    assert trunk_drift < 0.05  # stepping in place stays in place
    assert not any(info["fallback"] for info in log.qp_info)


def test_l1_holds_the_world_point_closer_than_pd_while_trotting() -> None:
    pd, l1pd = (_tool_error(_run("b1z1-walk-world", c)) for c in ("pd", "l1pd"))
    late = _run("b1z1-walk-world", "pd").t > 1.0
    assert 2.0 * l1pd[late].mean() < pd[late].mean()
    assert l1pd[late].mean() < 0.015


@pytest.mark.parametrize("controller", ["pd", "l1pd"])
def test_trotting_forward_at_the_commanded_speed(controller: str) -> None:
    log = _run("b1z1-walk", controller)
    s = load_scenario("b1z1-walk")
    assert log.status == "ok", log.message
    walked = log.trunk[-1, 0] - log.trunk[0, 0]
    commanded = s.gait.speed * (log.t[-1] - s.gait.start_time)
    assert walked == pytest.approx(commanded, rel=0.05)
    assert log.slip[-1].max() < SLIP_LIMIT_M
    assert abs(log.trunk[-1, 1] - log.trunk[0, 1]) < 0.05  # straight ahead
    # every tick's QP solves, touchdowns included (a failed warm start is retried cold)
    assert not any(info["fallback"] for info in log.qp_info)


def _height_rms(log) -> float:
    return float(np.sqrt(np.mean((log.trunk[:, 2] - log.trunk[0, 2]) ** 2)))


def test_l1_on_the_trunk_carries_an_unknown_load_while_walking() -> None:
    pd, l1pd = _run("b1z1-walk-carry", "pd"), _run("b1z1-walk-carry", "l1pd")
    assert pd.status == "ok" and l1pd.status == "ok", (pd.message, l1pd.message)
    assert 3.0 * _height_rms(l1pd) < _height_rms(pd)
    assert _height_rms(l1pd) < 0.02
    unloaded = _tool_error(_run("b1z1-walk", "l1pd"))
    assert np.sqrt(np.mean(_tool_error(l1pd) ** 2)) < 2.0 * np.sqrt(np.mean(unloaded ** 2))
    assert l1pd.slip[-1].max() < SLIP_LIMIT_M


def test_the_crawl_walks_with_over_90_percent_of_its_legs_bound_at_the_strongest_stance(
        ) -> None:
    """``b1z1-walk-heavy`` (5 s of crawling at the strongest stance, duty 0.85): its
    unknown 155 kg trunk load is at least 90 % of the heaviest load three feet carry there
    (``load_bound``, of the run's own start); L1 on the trunk walks its 0.5 m within 5 %,
    the height within 1.5 cm RMS (9.3 mm: the calves work at their limits), no foot
    slipping 2 cm. In its first 2.5 s the trunk PD falls (it sinks under the load it does
    not know), and so does the L1 crawl at duty 0.75, whose swings follow each other with
    no four-foot phase in which to move the weight over the next support triangle."""
    from scenarios import models
    from wbc.legged.load_bound import load_bound

    s = load_scenario("b1z1-walk-heavy")
    robot = models.controller_robot(s)
    bound = load_bound(robot, models.initial_configuration(s), 3)
    assert s.plant.trunk_load >= 0.9 * bound.load
    l1pd = simulate(s, "l1pd")
    assert l1pd.status == "ok", l1pd.message
    assert l1pd.trunk[-1, 0] - l1pd.trunk[0, 0] == pytest.approx(0.1 * 5.0, rel=0.05)
    assert _height_rms(l1pd) < 0.015
    assert l1pd.slip[-1].max() < SLIP_LIMIT_M
    pd = simulate(load_scenario("b1z1-walk-heavy", ["duration=2.5"]), "pd")
    assert pd.status == "fell" and pd.t[-1] < 1.5, pd.message
    brisk = simulate(load_scenario("b1z1-walk-heavy", ["duration=2.5",
                                                      "gait.duty_factor=0.75"]), "l1pd")
    assert brisk.status == "fell", brisk.message


def test_without_the_force_mpc_the_pure_trot_falls_under_the_load() -> None:
    # the same scenario with the least-norm split of the trunk's wrench instead of the MPC:
    # two diagonal feet cannot hold the trunk's moments tick by tick, the legs saturate
    s = load_scenario("b1z1-walk-carry", ["duration=3.0", "gait.mpc.enabled=false"])
    log = simulate(s, "l1pd")
    assert log.status == "fell", log.message
    assert "fell at t = " in log.message and log.t[-1] < 3.0


def test_standing_the_trunk_loop_removes_the_sag_of_an_unknown_load() -> None:
    s = load_scenario("b1z1-reach", ["duration=2.5", "plant.trunk_load=30",
                                     "controller.trunk.adaptive=true"])
    sag = {c: simulate(s, c).trunk[:, 2] for c in ("pd", "l1pd")}
    sag = {c: z[0] - z[-250:].mean() for c, z in sag.items()}
    assert sag["pd"] > 0.01 and abs(sag["l1pd"]) < 0.003


@pytest.mark.parametrize(("setting", "key"), [("gait.period=5.0", "gait.period"),
                                              ("gait.duty_factor=0.3", "gait.duty_factor"),
                                              ("gait.speed=0.9", "gait.speed"),
                                              ('gait.kind="gallop"', "gait.kind"),
                                              ("gait.mpc.horizon=0", "gait.mpc.horizon"),
                                              ("gait.mpc.step=0.5", "gait.mpc.step"),
                                              ("controller.trunk.k=-1", "controller.trunk.k")])
def test_unsupported_gaits_are_refused_before_the_run(setting: str, key: str) -> None:
    done = subprocess.run([sys.executable, "-m", "scenarios", "check", "b1z1-walk", "--set",
                           setting], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.startswith(f"l1wbc: error: {key} = ") and "Traceback" not in done.stderr


def test_a_walking_run_gets_a_gait_figure_and_a_standing_one_does_not() -> None:
    from scenarios.figures import build_figures

    walking = simulate(load_scenario("b1z1-walk-world", ["duration=1.3"]), "l1pd")
    figures = build_figures([walking], "walk")
    assert "gait" in figures
    timeline = figures["gait"].axes[0]
    bars = [c for c in timeline.collections if c.get_label().endswith("_foot")]
    assert [c.get_label() for c in bars] == list(walking.meta["contacts"])
    stances = [len(c.get_paths()) for c in bars]
    from scenarios.plots import runs

    assert stances == [len(runs(walking.in_contact[:, i])) for i in range(4)]
    assert min(stances) >= 2  # every foot has landed again at least once
    height = figures["gait"].axes[1].lines[0]  # (one column: stance, height, angles)
    np.testing.assert_allclose(height.get_ydata(),
                               1e3 * (walking.trunk[:, 2] - walking.trunk[0, 2]))
    # on shaped ground the errors are against the reference the run logged, as measured
    shifted = walking.trunk.copy()
    shifted[:, 2] -= 0.01  # a reference 10 mm below the trunk
    shaped = RunLog(walking.controller, walking.scenario,
                    {**walking.arrays, "trunk_reference": shifted}, meta=walking.meta)
    panel = build_figures([shaped], "walk")["gait"].axes[1]
    np.testing.assert_allclose(panel.lines[0].get_ydata(), 10.0)
    assert panel.get_title().startswith("trunk height - reference height")
    standing = simulate(load_scenario("b1z1-reach", ["duration=0.3"]), "pd")
    assert "gait" not in build_figures([standing], "stand")


def test_the_trunk_loop_has_its_own_design_checks() -> None:
    done = subprocess.run([sys.executable, "-m", "scenarios", "check", "b1z1-walk-carry"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    trunk = done.stdout.split("[trunk loop of the L1 controllers (height, roll, pitch)]")[1]
    for check in ("a_m_hurwitz", "controllable", "filter_loop_stable", "c0_identity"):
        assert any(line.startswith(check) and " pass " in line for line in trunk.splitlines())
    assert "the trunk loop runs inside the whole-body QP" in trunk
    plain = subprocess.run([sys.executable, "-m", "scenarios", "check", "b1z1-walk"],
                           capture_output=True, text=True, timeout=120)
    assert "trunk loop" not in plain.stdout  # no trunk loop, no block

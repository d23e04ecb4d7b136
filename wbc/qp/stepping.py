"""Stepping inside ``qp_wbc``: the gait's per-tick state on a legged robot.

:class:`GaitPlan` is what a scenario's ``[gait]`` table sets. :class:`Stepper` turns it,
tick by tick, into what the whole-body QP needs:

* which feet are in stance (:attr:`PointContact.active <wbc.qp.contacts.PointContact>`
  is switched; the QP keeps its dimensions);
* for each swing foot, a desired acceleration [m/s^2, world] that tracks a
  :class:`~wbc.gait.SwingTrajectory` planned at lift-off to a Raibert touchdown point,
  ``a = a_traj + kp (p_traj - p) + kd (v_traj - v)``;
* the trunk's reference drift: the trunk moves at ``speed`` along the world x axis from
  ``start_time`` on (the trunk PD of ``qp_wbc`` tracks it).

Before ``start_time`` all feet stand; the schedule's clock starts then.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wbc.gait import Gait, SwingTrajectory, check_gait, gait, raibert_touchdown


@dataclass(frozen=True)
class GaitPlan:
    """The gait of a legged robot (``[gait]``).

    Attributes:
        kind: ``"stand"``, ``"trot"`` or ``"crawl"``.
        period: gait cycle [s].
        duty_factor: stance fraction of a cycle (None: 0.5 trot, 0.75 crawl, 1 stand).
        speed: commanded trunk speed along world x [m/s] (0: stepping in place).
        step_height: swing apex above the ground line [m].
        start_time: when stepping starts [s] (standing before).
        swing_kp, swing_kd: swing-foot tracking gains [1/s^2, 1/s].
    """

    kind: str = "stand"
    period: float = 0.5
    duty_factor: float | None = None
    speed: float = 0.0
    step_height: float = 0.08
    start_time: float = 0.5
    swing_kp: float = 900.0
    swing_kd: float = 60.0

    @property
    def schedule(self) -> Gait:
        """The contact schedule (:func:`wbc.gait.gait`)."""
        return gait(self.kind, self.period, self.duty_factor)

    def check(self) -> None:
        """Refuse settings the gait layer does not support (ConfigError naming the key)."""
        check_gait(self.kind, self.period, self.schedule.duty_factor, self.speed,
                   self.step_height)

    @property
    def walking(self) -> bool:
        """True when some foot ever leaves the ground."""
        return self.kind != "stand"


class Stepper:
    """The gait's state along one run (built by ``qp_wbc`` for a robot's feet)."""

    def __init__(self, plan: GaitPlan, feet: tuple[str, ...]) -> None:
        self.plan, self.feet = plan, feet
        self.schedule = plan.schedule
        self._offsets: np.ndarray | None = None
        self._swings: dict[int, SwingTrajectory] = {}
        self._lift_off: dict[int, float] = {}
        self._stance = np.ones(len(feet), dtype=bool)

    def trunk_drift(self, t: float) -> tuple[float, float]:
        """Displacement [m] and velocity [m/s] of the trunk reference along world x."""
        elapsed = max(t - self.plan.start_time, 0.0)
        moving = t >= self.plan.start_time
        return self.plan.speed * elapsed, self.plan.speed if moving else 0.0

    def update(self, kin, t: float, trunk_xy: np.ndarray, trunk_velocity_xy: np.ndarray
               ) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        """(stance of each foot, {foot index: desired foot acceleration}) at time t.

        ``trunk_xy`` / ``trunk_velocity_xy``: the measured trunk position [m] and velocity
        [m/s] in the world's horizontal plane. Touchdown points are planned about the
        trunk's REFERENCE (its start plus the commanded drift), so that a trunk pushed off
        its reference is brought back over the footprint rather than followed by it; the
        measured velocity enters through Raibert's correction."""
        if self._offsets is None:  # the standing footprint, relative to the trunk
            positions = [kin.position(f) for f in self.feet]
            self._trunk0 = np.asarray(trunk_xy, float).copy()
            self._offsets = np.array([p[:2] - trunk_xy for p in positions])
            self._ground = np.array([p[2] for p in positions])
        reference_xy = self._trunk0 + [self.trunk_drift(t)[0], 0.0]
        clock = t - self.plan.start_time
        stance = (np.ones(len(self.feet), dtype=bool) if clock < 0.0 or not self.plan.walking
                  else self.schedule.in_stance(clock))
        command = np.array([self.plan.speed, 0.0])
        for i in np.flatnonzero(self._stance & ~stance):  # lift-off now: plan the swing
            landing = raibert_touchdown(reference_xy + self._offsets[i], trunk_velocity_xy,
                                        command, self.schedule.swing_time,
                                        self.schedule.stance_time)
            end = np.array([landing[0], landing[1], self._ground[i]])
            self._swings[i] = SwingTrajectory(kin.position(self.feet[i]), end,
                                              self.schedule.swing_time, self.plan.step_height)
            self._lift_off[i] = t
        self._stance = stance
        targets: dict[int, np.ndarray] = {}
        for i in np.flatnonzero(~stance):  # only swing feet are looked up after the first tick
            position = kin.position(self.feet[i])
            swing = self._swings.get(i)
            if swing is None:  # swinging from the first tick: start where the foot is
                swing = self._swings[i] = SwingTrajectory(
                    position, position, self.schedule.swing_time, self.plan.step_height)
                self._lift_off[i] = t
            p_ref, v_ref, a_ref = swing.at(t - self._lift_off[i])
            velocity = kin.velocity(self.feet[i])
            targets[int(i)] = (a_ref + self.plan.swing_kp * (p_ref - position)
                               + self.plan.swing_kd * (v_ref - velocity))
        return stance, targets

"""Stepping: the gait's per-tick state on a legged robot (the legged layer of ``qp_wbc``).

:class:`GaitPlan` is what a scenario's ``[gait]`` table sets. :class:`Stepper` turns it,
tick by tick, into what the legged plan (:class:`~wbc.legged.plan.LeggedPlan`) needs:

* which feet are in stance;
* for each swing foot, a desired acceleration [m/s^2, world] that tracks a
  :class:`~wbc.legged.gait.SwingTrajectory` planned at lift-off to a Raibert touchdown point,
  ``a = a_traj + kp (p_traj - p) + kd (v_traj - v)``;
* the trunk's reference drift: the trunk moves at ``speed`` along the world x axis from
  ``start_time`` on (the trunk PD tracks it, :mod:`wbc.legged.trunk`).

Before ``start_time`` all feet stand; the schedule's clock starts then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robots.errors import ConfigError
from wbc.legged.gait import Gait, SwingTrajectory, check_gait, gait, raibert_touchdown
from wbc.legged.mpc import MPCSettings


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
        mpc: the stance forces' planner (:class:`~wbc.legged.mpc.MPCSettings`; off: the
            least-norm split of the trunk's wrench at each tick).
    """

    kind: str = "stand"
    period: float = 0.5
    duty_factor: float | None = None
    speed: float = 0.0
    step_height: float = 0.08
    start_time: float = 0.5
    swing_kp: float = 900.0
    swing_kd: float = 60.0
    mpc: MPCSettings = field(default_factory=MPCSettings)

    @property
    def schedule(self) -> Gait:
        """The contact schedule (:func:`wbc.legged.gait.gait`)."""
        return gait(self.kind, self.period, self.duty_factor)

    def check(self) -> None:
        """Refuse settings the gait layer does not support (ConfigError naming the key)."""
        if self.duty_factor is not None and not 0.0 < self.duty_factor <= 1.0:
            raise ConfigError("gait.duty_factor", self.duty_factor,
                              "must lie in (0, 1] (a stand ignores it)")
        check_gait(self.kind, self.period, self.schedule.duty_factor, self.speed,
                   self.step_height)
        self.mpc.check()

    @property
    def walking(self) -> bool:
        """True when some foot ever leaves the ground."""
        return self.kind != "stand"


TOUCHDOWN_PROGRESS = 0.8
"""A swing foot this far through its swing [fraction] that is already on the ground has
landed early: it stands from then on (flat ground, known from the standing footprint)."""
TOUCHDOWN_HEIGHT_M = 5e-4
"""On the ground: the foot within this of its ground line [m]."""


class Stepper:
    """The gait's state along one run (built by ``qp_wbc`` for a robot's feet).

    The schedule decides when a foot lifts off. It also decides when it lands, except that
    a foot which reaches the ground late in its swing (``TOUCHDOWN_PROGRESS``), a little
    ahead of the clock, stands from that tick on: otherwise the swing task lifts it off
    again for the few milliseconds left, and it touches down twice."""

    def __init__(self, plan: GaitPlan, feet: tuple[str, ...]) -> None:
        self.plan, self.feet = plan, feet
        self.schedule = plan.schedule
        self._offsets: np.ndarray | None = None
        self._swings: dict[int, SwingTrajectory] = {}
        self._lift_off: dict[int, float] = {}
        self._stance = np.ones(len(feet), dtype=bool)
        self._early = np.zeros(len(feet), dtype=bool)  # landed before the schedule said so
        self.early_touchdowns = 0
        """Touchdowns that came before the schedule's (the foot stood from then on)."""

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
            self._frames = tuple(kin.robot.frame_id(f) for f in self.feet)
            positions = kin.points(self._frames)[0]
            self._trunk0 = np.asarray(trunk_xy, float).copy()
            self._offsets = positions[:, :2] - self._trunk0
            self._ground = positions[:, 2].tolist()
        positions, velocities = kin.points(self._frames)
        clock = t - self.plan.start_time
        # per foot in Python floats: four feet cost less than numpy's per-call overhead
        # (Gait.phases; the same operations as stance_of / progress_of, the same numbers)
        if clock >= 0.0 and self.plan.walking:
            stance = self._stance_at(clock, positions)
        else:
            stance = [True] * len(self.feet)
        previous = self._stance
        lifting = [i for i, down in enumerate(stance) if previous[i] and not down]
        if lifting:  # lift-off now: plan the swing
            reference_xy = self._trunk0 + [self.trunk_drift(t)[0], 0.0]
            command = np.array([self.plan.speed, 0.0])
        for i in lifting:
            landing = raibert_touchdown(reference_xy + self._offsets[i], trunk_velocity_xy,
                                        command, self.schedule.swing_time,
                                        self.schedule.stance_time)
            end = np.array([landing[0], landing[1], self._ground[i]])
            self._swings[i] = SwingTrajectory(positions[i].copy(), end,
                                              self.schedule.swing_time, self.plan.step_height)
            self._lift_off[i] = t
        self._stance = stance_array = np.array(stance)
        targets: dict[int, np.ndarray] = {}
        kp, kd = self.plan.swing_kp, self.plan.swing_kd
        for i, down in enumerate(stance):
            if down:
                continue
            swing = self._swings.get(i)
            if swing is None:  # swinging from the first tick: start where the foot is
                swing = self._swings[i] = SwingTrajectory(
                    positions[i].copy(), positions[i].copy(), self.schedule.swing_time,
                    self.plan.step_height)
                self._lift_off[i] = t
            p_ref, v_ref, a_ref = swing.at(t - self._lift_off[i])
            p_ref -= positions[i]
            v_ref -= velocities[i]
            targets[i] = a_ref + kp * p_ref + kd * v_ref
        return stance_array, targets

    def _stance_at(self, clock: float, positions: np.ndarray) -> list[bool]:
        """The schedule's stance at ``clock`` (time since the gait started [s]), plus the
        swing feet that have landed early (kept down until the schedule's own stance
        begins); ``positions``: the feet's (n, 3) [m]."""
        duty = self.schedule.duty_factor
        phases = self.schedule.phases(clock)
        stance = [True] * len(phases) if duty >= 1.0 else [p < duty for p in phases]
        early = self._early
        for i, down in enumerate(stance):
            if down:
                early[i] = False  # the schedule has caught up
            elif not early[i] and (phases[i] - duty) / (1.0 - duty) >= TOUCHDOWN_PROGRESS \
                    and positions[i, 2] <= self._ground[i] + TOUCHDOWN_HEIGHT_M:
                early[i] = True
                self.early_touchdowns += 1
        return [down or bool(early[i]) for i, down in enumerate(stance)]

    def horizon(self, kin, t: float, steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(stance (steps, nf) bool, foot positions (steps, nf, 3) [m, world]) over
        ``steps`` steps of ``dt`` [s] from t, for a force planner: the first step is the
        current stance (early landings included), step k the schedule's at t + k dt.

        A foot standing now stays where it is until it lifts off; a swinging foot lands on
        its planned touchdown point; a foot that lifts off and lands again within the
        horizon lands where Raibert's heuristic would put it for a trunk on its reference
        (under its nominal position at mid-stance). Positions during a swing are the
        current ones (the planner gives swing feet no force). Call after :meth:`update`
        at the same tick."""
        schedule, nf = self.schedule, len(self.feet)
        start, period, duty = self.plan.start_time, schedule.period, schedule.duty_factor
        now = kin.points(self._frames)[0].tolist() if self._offsets is not None else \
            [list(kin.position(f)) for f in self.feet]
        # in Python floats, step by step and foot by foot: steps x 4 feet cost less than
        # numpy's per-call overhead (the same operations, so the same numbers)
        clock_now = t - start
        starts = [t + k * dt for k in range(steps)]  # when each step starts
        positions = [[list(p) for p in now] for _ in range(steps)]
        walking = self.plan.walking and duty < 1.0
        current = [bool(down) for down in self._stance]
        if not walking:
            stance = [[True] * nf for _ in range(steps)]
            stance[0] = current
            return np.array(stance, dtype=bool), np.array(positions)
        phases = [schedule.phases(k_start - start) for k_start in starts]
        stance = [[(k_start - start < 0.0) or p < duty for p in row]
                  for k_start, row in zip(starts, phases, strict=True)]
        stance[0] = current
        phases_now = schedule.phases(max(clock_now, 0.0))  # before the start: at the start
        speed, half_stance = self.plan.speed, 0.5 * schedule.stance_time
        for i in range(nf):
            phase_now = phases_now[i]
            if current[i]:  # the current stance ends at the next lift-off
                lift_off = max(t, start) + ((duty - phase_now) % 1.0) * period
                if clock_now < 0.0 and phase_now >= duty:  # swings from the start
                    lift_off = start
                for k in range(steps):
                    if starts[k] < lift_off:
                        stance[k][i] = True  # a foot that landed early stands on
                first_landing = math.inf
            else:
                lift_off = t
                first_landing = t + (1.0 - phase_now) * period
            swing = self._swings.get(i)
            for k in range(steps):
                if not (stance[k][i] and starts[k] > lift_off):
                    continue
                landing = starts[k] - phases[k][i] * period
                if swing is not None and abs(landing - first_landing) < 0.5 * dt:
                    positions[k][i] = swing.end.tolist()
                else:  # under the nominal foot position of a trunk on its reference
                    drift = speed * max(landing + half_stance - start, 0.0)  # trunk_drift's
                    positions[k][i] = [(self._trunk0[0] + drift) + self._offsets[i, 0],
                                       (self._trunk0[1] + 0.0) + self._offsets[i, 1],
                                       self._ground[i]]
        return np.array(stance, dtype=bool), np.array(positions)

"""Stepping: the gait's per-tick state on a legged robot (the legged layer of ``qp_wbc``).

:class:`~wbc.legged.gait_plan.GaitPlan` is what a scenario's ``[gait]`` table sets.
:class:`Stepper` turns it, tick by tick, into what the legged plan
(:class:`~wbc.legged.plan.LeggedPlan`) needs:

* which feet are in stance;
* for each swing foot, a desired acceleration [m/s^2, world] that tracks a
  :class:`~wbc.legged.gait.SwingTrajectory` planned at lift-off to a Raibert touchdown point
  (on shaped ground moved off its uneven spots, :mod:`wbc.legged.footholds`),
  ``a = a_traj + kp (p_traj - p) + kd (v_traj - v)``;
* the trunk's reference path: the commanded twist (``speed`` along the trunk's heading
  from ``start_time`` on, or the keyframes of ``velocity``) integrated from the trunk's
  start pose (:mod:`wbc.legged.velocity`; the trunk PD tracks it, :mod:`wbc.legged.trunk`).

Before ``start_time`` all feet stand; the schedule's clock starts then. From a gait
switch's time on, no foot lifts off; once every foot is down, the switch's gait starts its
clock (:mod:`wbc.legged.gait_plan`).
"""

from __future__ import annotations

import math

import numpy as np

from robots.extension import extension
from robots.terrain import Ground, shaped
from wbc.legged.footholds import safe_foothold
from wbc.legged.gait import SwingTrajectory, raibert_touchdown
from wbc.legged.gait_plan import GaitPlan, GaitSwitch
from wbc.legged.velocity import PlacedPath

TOUCHDOWN_PROGRESS = 0.8
"""A swing foot this far through its swing [fraction] that is already on the ground has
landed early: it stands from then on (the ground's height known: the standing footprint
on flat ground, plus the ground's shape where it is given)."""
TOUCHDOWN_HEIGHT_M = 5e-4
"""On the ground: the foot within this of its ground line [m]."""


class Stepper:
    """The gait's state along one run (built by ``qp_wbc`` for a robot's feet).

    The schedule decides when a foot lifts off. It also decides when it lands, except that
    a foot which reaches the ground late in its swing (``TOUCHDOWN_PROGRESS``), a little
    ahead of the clock, stands from that tick on: otherwise the swing task lifts it off
    again for the few milliseconds left, and it touches down twice."""

    def __init__(self, plan: GaitPlan, feet: tuple[str, ...],
                 ground: Ground | None = None, compiled: bool = True) -> None:
        self.plan, self.feet = plan, feet
        self.ground = shaped(ground)
        """The ground's shape the footholds land on (None: flat, z = 0)."""
        self.compiled = compiled
        """Take the ticks between events in the extension's ``GaitStep`` where it is built,
        on flat ground and the compiled kinematics pass (the same numbers: a test)."""
        self._step = None  # the GaitStep of the run (built at the first update)
        self.compiled_updates = 0
        """Calls of :meth:`update` the compiled step took (the others: the Python code)."""
        self._offsets_of: tuple = (None, None)  # (the schedule, its offsets as an array)
        self.schedule = plan.schedule
        """The contact schedule of the gait that runs now."""
        self.origin = plan.start_time
        """When that gait's clock started [s]."""
        self.walking = plan.kind != "stand"
        """Whether that gait lifts feet."""
        self._switches: list[GaitSwitch] = list(plan.switch)
        self._settling = False  # a switch has begun: no lift-offs until every foot is down
        self.switches_done: list[tuple[float, float, str]] = []
        """(switch time, when the new gait started [s], its kind) of each switch made."""
        self._offsets: np.ndarray | None = None
        self._swings: dict[int, SwingTrajectory] = {}
        self._lift_off: dict[int, float] = {}
        self._stance = np.ones(len(feet), dtype=bool)
        self._touchdown = [-math.inf] * len(feet)  # when each foot last landed [s]
        self._early = np.zeros(len(feet), dtype=bool)  # landed before the schedule said so
        self.early_touchdowns = 0
        """Touchdowns that came before the schedule's (the foot stood from then on)."""
        self.updates = 0
        """Calls of :meth:`update` so far (a problem built from a tick's state checks that
        the stepper is still at that tick)."""
        self.moved_footholds = 0
        """Touchdown points moved off an uneven spot of the ground
        (:func:`~wbc.legged.footholds.safe_foothold`)."""
        self.placed: PlacedPath | None = None
        """The command's path placed where the trunk starts (:meth:`place`)."""
        self._height = 0.0  # the trunk's start height above the feet [m]
        self._z0: float | None = None

    def place(self, x0: float, y0: float, yaw0: float, z0: float | None = None
              ) -> PlacedPath:
        """Start the trunk's path at (x0, y0) [m] with heading yaw0 [rad] (world), the
        trunk at height z0 [m] (the footholds' turning term; None: left out): called at the
        run's first tick (else :meth:`update` starts it at the trunk's position, heading
        0)."""
        self.placed = PlacedPath(self.plan.path, x0, y0, yaw0)
        self._z0 = z0
        return self.placed

    def _hip(self, i: int, t: float) -> tuple[float, float]:
        """Where foot i's standing position is at time t [s] for a trunk on its path
        (x, y) [m, world]: its start offset from the trunk, carried and turned along."""
        x, y, _, _, _, _, turn, _, _ = self.placed.planar(t)
        ox, oy = self._offsets[i, 0], self._offsets[i, 1]
        if turn != 0.0:
            c, s = math.cos(turn), math.sin(turn)
            ox, oy = c * ox - s * oy, s * ox + c * oy
        return x + ox, y + oy

    def _ground_at(self, i: int, x: float, y: float) -> float:
        """Foot i's frame height [m] standing at (x, y): the ground's height there plus the
        frame's height above the ground at the start."""
        if self.ground is None:
            return self._ground[i]
        return self._ground[i] + float(self.ground.height(x, y))

    def nominal_feet(self, t: float) -> list[tuple[float, float]] | None:
        """Each foot's standing position (x, y) [m, world] at time t for a trunk on its
        path (its start offset carried and turned along), or None before the first
        :meth:`update`."""
        if self._offsets is None or self.placed is None:
            return None
        return [self._hip(i, t) for i in range(len(self.feet))]

    def update(self, kin, t: float, trunk_xy: np.ndarray, trunk_velocity_xy: np.ndarray
               ) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        """(stance of each foot, {foot index: desired foot acceleration}) at time t.

        ``trunk_xy`` / ``trunk_velocity_xy``: the measured trunk position [m] and velocity
        [m/s] in the world's horizontal plane. Touchdown points are planned about the
        trunk's REFERENCE (its start plus the commanded drift), so that a trunk pushed off
        its reference is brought back over the footprint rather than followed by it; the
        measured velocity enters through Raibert's correction."""
        self.updates += 1
        if self._offsets is None:  # the standing footprint, relative to the trunk
            self._frames = tuple(kin.robot.frame_id(f) for f in self.feet)
            positions = kin.points(self._frames)[0]
            self._trunk0 = np.asarray(trunk_xy, float).copy()
            self._offsets = positions[:, :2] - self._trunk0
            self._ground = positions[:, 2].tolist()  # (above the ground, where shaped)
            if self.ground is not None:
                self._ground = (positions[:, 2] - self.ground.height(
                    positions[:, 0], positions[:, 1])).tolist()
            if self.placed is None:
                self.place(float(self._trunk0[0]), float(self._trunk0[1]), 0.0)
            if self._z0 is not None:
                self._height = self._z0 - sum(self._ground) / len(self._ground)
            self._step = self._compiled_step(kin)
        previous = self._stance
        if self._switches and not self._settling and t >= self._switches[0].time - 1e-12:
            self._settling = True  # from now on no foot lifts off
        if self._step is not None and not self._settling and self.walking \
                and t - self.origin >= 0.0:
            out = self._between_events(kin, t, previous)
            if out is not None:
                return out
        positions, velocities = kin.points(self._frames)
        stance = self._scheduled(t, positions)
        if self._settling:
            stance = [down or bool(before) for down, before in zip(stance, previous,
                                                                  strict=True)]
            if all(stance):  # every foot down: the new gait starts its cycle now
                self._start(self._switches.pop(0), t)
                stance = self._scheduled(t, positions)
        for i, down in enumerate(stance):
            if down and not previous[i]:
                self._touchdown[i] = t
        lifting = [i for i, down in enumerate(stance) if previous[i] and not down]
        if lifting:  # lift-off now: plan the swing
            now = self.placed.at(t)
            command, yaw_rate = (now.vx, now.vy), now.yaw_rate
            # under the hip at the middle of the next stance, for a trunk on its path
            middle = t + self.schedule.swing_time + 0.5 * self.schedule.stance_time
        for i in lifting:
            landing = raibert_touchdown(self._hip(i, middle), trunk_velocity_xy, command,
                                        height=self._height, yaw_rate=yaw_rate)
            if self.ground is not None:  # off the ground's edges, along the foot's travel
                x, y = float(landing[0]), float(landing[1])
                landing = safe_foothold(self.ground, x, y, x - positions[i, 0],
                                        y - positions[i, 1])
                if landing != (x, y):
                    self.moved_footholds += 1
            end = np.array([landing[0], landing[1],
                            self._ground_at(i, landing[0], landing[1])])
            self._swings[i] = SwingTrajectory(positions[i].copy(), end,
                                              self.schedule.swing_time, self.plan.step_height)
            self._lift_off[i] = t
            self._share_swing(i)
        self._stance = stance_array = np.array(stance)
        targets: dict[int, np.ndarray] = {}
        kp, kd = self.plan.swing_kp, self.plan.swing_kd
        if all(stance):
            return stance_array, targets
        position_list, velocity_list = positions.tolist(), velocities.tolist()
        for i, down in enumerate(stance):
            if down:
                continue
            swing = self._swings.get(i)
            if swing is None:  # swinging from the first tick: start where the foot is
                swing = self._swings[i] = SwingTrajectory(
                    positions[i].copy(), positions[i].copy(), self.schedule.swing_time,
                    self.plan.step_height)
                self._lift_off[i] = t
                self._share_swing(i)
            targets[i] = swing.target(t - self._lift_off[i], position_list[i],
                                      velocity_list[i], kp, kd)
        return stance_array, targets

    # -- the compiled step between events -------------------------------------------------

    def _compiled_step(self, kin):
        """The extension's ``GaitStep`` for this run, or None: not compiled, shaped ground
        (the ground's height is Python's), no compiled kinematics pass, or feet that are
        not consecutive frames of it. It owns the early-landing flags from now on (both
        steps read and write them) and mirrors the swing trajectories."""
        module = extension()
        computed = getattr(kin, "_computed", None)
        if not self.compiled or self.ground is not None or module is None \
                or not hasattr(module, "GaitStep") or computed is None:
            return None
        first = kin._first_row(self._frames)
        if first < 0:
            return None
        step = module.GaitStep(len(self.feet), first, [float(z) for z in self._ground],
                               float(self.plan.swing_kp), float(self.plan.swing_kd),
                               TOUCHDOWN_PROGRESS, TOUCHDOWN_HEIGHT_M)
        step.early[:] = self._early
        self._early = step.early
        return step

    def _share_swing(self, i: int) -> None:
        """Copy foot i's new swing trajectory into the compiled step's rows."""
        if self._step is not None:
            swing = self._swings[i]
            (travel, _) = swing._direction_floats
            self._step.swings[i] = [*swing._start_floats, *travel, swing.step_height,
                                    swing.duration, self._lift_off[i]]

    def _between_events(self, kin, t: float, previous: np.ndarray
                        ) -> tuple[np.ndarray, dict[int, np.ndarray]] | None:
        """:meth:`update`'s result from the compiled step, or None on a tick with an event
        (a foot lifts off, or swings without a trajectory), which the Python code takes
        from the same state."""
        schedule = self.schedule
        known, offsets = self._offsets_of
        if known is not schedule:
            offsets = np.array(schedule.offsets, dtype=float)
            self._offsets_of = (schedule, offsets)
        kin._check()  # (a stale Kinematics is refused, as kin.points refuses it)
        computed = kin._computed
        out = self._step.step(t, t - self.origin, schedule.period, offsets,
                              schedule.duty_factor, previous, computed.positions,
                              computed.velocities)
        if out is None:
            return None
        stance, targets, landings, landed = out
        self.compiled_updates += 1
        self.early_touchdowns += landings
        if landed:
            for i in range(len(self.feet)):
                if landed >> i & 1:
                    self._touchdown[i] = t
        self._stance = stance
        return stance, {i: targets[i] for i, down in enumerate(stance.tolist()) if not down}

    def ramp(self, t: float, duration: float) -> list[float]:
        """Each foot's force ramp s in [0, 1] at time t (call after :meth:`update`): 0 in
        the air; in stance, the time since its touchdown and the time to its scheduled
        lift-off, each over ``duration`` [s], the smaller, clipped to 1 (a foot that
        stands on through a gait switch or a stand has no lift-off ahead)."""
        schedule, duty = self.schedule, self.schedule.duty_factor
        walking = self.walking and duty < 1.0 and not self._settling
        cutoff = self._switches[0].time if self._switches else math.inf
        phases = schedule.phases(max(t - self.origin, 0.0)) if walking else ()
        out = []
        for i, down in enumerate(self._stance):
            if not down:
                out.append(0.0)
                continue
            since = t - self._touchdown[i]
            if walking:
                lift_off = self._next_lift_off(t, phases[i])
                until = lift_off - t if lift_off < cutoff - 1e-12 else math.inf
            else:
                until = math.inf
            out.append(min(1.0, max(0.0, min(since, until) / duration)))
        return out

    def _next_lift_off(self, t: float, phase: float) -> float:
        """When a foot standing at time t [s] lifts off next [s], ``phase`` its phase in
        the running gait (its clock held at 0 before the gait starts): a foot whose phase
        is a swing's before the start lifts off at the start."""
        duty = self.schedule.duty_factor
        if t < self.origin and phase >= duty:  # swings from the start
            return self.origin
        return max(t, self.origin) + ((duty - phase) % 1.0) * self.schedule.period

    def horizon_ramp(self, t: float, steps: int, dt: float, duration: float
                     ) -> np.ndarray:
        """The force ramps (steps, nf) over a force planner's horizon (:meth:`horizon`'s
        steps): step 0 is :meth:`ramp` now, step k the schedule's at t + k dt (the time
        since the stance began on the schedule and to its lift-off, over ``duration``;
        1 for a foot standing since before the gait started, or past a switch)."""
        out = np.ones((steps, len(self.feet)))
        out[0] = self.ramp(t, duration)
        schedule, duty = self.schedule, self.schedule.duty_factor
        if not (self.walking and duty < 1.0) or self._settling:
            return out
        cutoff = self._switches[0].time if self._switches else math.inf
        period = schedule.period
        for k in range(1, steps):
            start = t + k * dt
            clock = start - self.origin
            if clock < 0.0:
                continue
            for i, phase in enumerate(schedule.phases(clock)):
                if phase >= duty:
                    out[k, i] = 0.0  # (swinging: the planner gives it no force)
                    continue
                # (a stance that began at or before the gait's start: standing all along)
                since = phase * period if clock > phase * period + 1e-9 else math.inf
                lift_off = start + (duty - phase) * period
                until = lift_off - start if lift_off < cutoff - 1e-12 else math.inf
                out[k, i] = min(1.0, max(0.0, min(since, until) / duration))
        return out

    def _scheduled(self, t: float, positions: np.ndarray) -> list[bool]:
        """The running gait's stance at time t (early landings included)."""
        clock = t - self.origin
        # per foot in Python floats: four feet cost less than numpy's per-call overhead
        # (Gait.phases; the same operations as stance_of / progress_of, the same numbers)
        if clock >= 0.0 and self.walking:
            return self._stance_at(clock, positions)
        return [True] * len(self.feet)

    def _start(self, switch: GaitSwitch, t: float) -> None:
        """Start ``switch``'s gait at time t [s] (every foot is down)."""
        self.switches_done.append((switch.time, t, switch.kind))
        self.schedule = self.plan.schedule_of(switch)
        self.origin, self.walking = t, switch.kind != "stand"
        self._settling = False
        self._early[:] = False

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
                    and positions[i, 2] <= self._ground_at(i, positions[i, 0],
                                                           positions[i, 1]) \
                    + TOUCHDOWN_HEIGHT_M:
                early[i] = True
                self.early_touchdowns += 1
        return [down or bool(early[i]) for i, down in enumerate(stance)]

    def feet_now(self, kin) -> list[list[float]]:
        """The feet's positions (nf lists of 3) [m, world] at ``kin``: what :meth:`horizon`
        starts from."""
        return kin.points(self._frames)[0].tolist() if self._offsets is not None else \
            [list(kin.position(f)) for f in self.feet]

    def horizon(self, kin, t: float, steps: int, dt: float, now: list[list[float]] | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """(stance (steps, nf) bool, foot positions (steps, nf, 3) [m, world]) over
        ``steps`` steps of ``dt`` [s] from t, for a force planner: the first step is the
        current stance (early landings included), step k the schedule's at t + k dt.

        A foot standing now stays where it is until it lifts off; a swinging foot lands on
        its planned touchdown point; a foot that lifts off and lands again within the
        horizon lands where Raibert's heuristic would put it for a trunk on its reference
        (under its nominal position at mid-stance). Positions during a swing are the
        current ones (the planner gives swing feet no force). Call after :meth:`update`
        at the same tick (``now``: :meth:`feet_now` of that tick, else read from ``kin``)."""
        schedule, nf = self.schedule, len(self.feet)
        start, period, duty = self.origin, schedule.period, schedule.duty_factor
        if now is None:
            now = self.feet_now(kin)
        # in Python floats, step by step and foot by foot: steps x 4 feet cost less than
        # numpy's per-call overhead (the same operations, so the same numbers)
        clock_now = t - start
        starts = [t + k * dt for k in range(steps)]  # when each step starts
        positions = [[list(p) for p in now] for _ in range(steps)]
        walking = self.walking and duty < 1.0
        current = [bool(down) for down in self._stance]
        if not walking:
            stance = [[True] * nf for _ in range(steps)]
            stance[0] = current
            return np.array(stance, dtype=bool), np.array(positions)
        # from a switch on, no foot lifts off (the gait after it is not foreseen: its first
        # lift-offs are a stance change, which replans at once)
        cutoff = t if self._settling else (self._switches[0].time if self._switches
                                           else math.inf)
        phases = [schedule.phases(k_start - start) for k_start in starts]
        stance = [[(k_start - start < 0.0) or p < duty for p in row]
                  for k_start, row in zip(starts, phases, strict=True)]
        stance[0] = current
        phases_now = schedule.phases(max(clock_now, 0.0))  # before the start: at the start
        half_stance = 0.5 * schedule.stance_time
        for i in range(nf):
            phase_now = phases_now[i]
            if current[i]:  # the current stance ends at the next lift-off
                lift_off = self._next_lift_off(t, phase_now)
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
                else:  # under the nominal foot position of a trunk on its path
                    x, y = self._hip(i, landing + half_stance)
                    positions[k][i] = [x, y, self._ground_at(i, x, y)]
            if cutoff < math.inf:  # down when its next lift-off would come after the cutoff
                for k in range(steps):
                    if not stance[k][i]:
                        continue
                    next_lift = lift_off if k == 0 and current[i] else \
                        starts[k] + ((duty - phases[k][i]) % 1.0) * period
                    if next_lift >= cutoff - 1e-12:
                        for later in range(k + 1, steps):
                            stance[later][i] = True
                            positions[later][i] = positions[k][i]
                        break
        return np.array(stance, dtype=bool), np.array(positions)

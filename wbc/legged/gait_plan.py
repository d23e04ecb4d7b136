"""What a scenario's ``[gait]`` table sets: :class:`GaitPlan`, and its gait switches.

A run starts standing; at ``start_time`` the gait ``kind`` starts its cycle. Each
``[[gait.switch]]`` entry (:class:`GaitSwitch`) changes the gait at its ``time``: from then
on no foot lifts off, the swings under way land, and when all feet are down the new gait
starts its cycle (a stand keeps them down). Between gaits there is always an instant with
every foot on the ground, so a trot can become a crawl, and a walk can stop and start again.

The trunk follows the velocity command (:mod:`wbc.legged.velocity`) throughout; while a
stand holds the feet down the command must be zero (checked).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

from robots.errors import ConfigError
from wbc.legged.gait import GAITS, MAX_STEP_LENGTH_M, MIN_DUTY, Gait, check_gait, gait
from wbc.legged.mpc import MPCSettings
from wbc.legged.velocity import TrunkPath, VelocityKeyframe, check_keyframes

MAX_FORCE_RAMP_S = 0.2
"""Longest ``gait.force_ramp`` [s]."""


@dataclass(frozen=True)
class GaitSwitch:
    """One ``[[gait.switch]]`` entry: change the gait at ``time``.

    Attributes:
        time: when the switch begins [s] (no lift-off from then on until every foot is
            down; then the new gait starts its cycle).
        kind: ``"stand"``, ``"trot"`` or ``"crawl"``.
        period: the new gait's cycle [s] (None: ``gait.period``).
        duty_factor: its stance fraction (None: 0.5 trot, 0.75 crawl).
    """

    time: float
    kind: str
    period: float | None = None
    duty_factor: float | None = None


@dataclass(frozen=True)
class GaitPlan:
    """The gait of a legged robot (``[gait]``).

    Attributes:
        kind: ``"stand"``, ``"trot"`` or ``"crawl"``.
        period: gait cycle [s].
        duty_factor: stance fraction of a cycle (None: 0.5 trot, 0.75 crawl, 1 stand).
        speed: commanded trunk speed along its start heading from ``start_time`` on [m/s]
            (0: stepping in place); a shorthand for one ``velocity`` keyframe.
        velocity: the commanded twist as keyframes in time (forward, lateral [m/s], yaw
            rate [rad/s]; :mod:`wbc.legged.velocity`), instead of ``speed``.
        step_height: swing apex above the ground line [m].
        start_time: when stepping starts [s] (standing before).
        switch: later changes of gait (:class:`GaitSwitch`), times increasing.
        swing_kp, swing_kd: swing-foot tracking gains [1/s^2, 1/s].
        mpc: the stance forces' planner (:class:`~wbc.legged.mpc.MPCSettings`; off: the
            least-norm split of the trunk's wrench at each tick).
        force_ramp: T [s]: a foot's normal force is capped at s m g, s rising from 0 to 1
            over T after its touchdown and falling to 0 over the last T before its
            scheduled lift-off (m g: the model's weight), so no contact switch makes its
            force jump (0: no ramps). A trot needs both pairs down that long, (duty - 0.5)
            period >= T, a crawl a landing foot and the next to lift, (duty - 0.75)
            period >= T.
    """

    kind: str = "stand"
    period: float = 0.5
    duty_factor: float | None = None
    speed: float = 0.0
    step_height: float = 0.08
    start_time: float = 0.5
    swing_kp: float = 900.0
    swing_kd: float = 60.0
    velocity: list[VelocityKeyframe] = field(default_factory=list)
    switch: list[GaitSwitch] = field(default_factory=list)
    mpc: MPCSettings = field(default_factory=MPCSettings)
    force_ramp: float = 0.0

    @property
    def schedule(self) -> Gait:
        """The contact schedule (:func:`wbc.legged.gait.gait`)."""
        return gait(self.kind, self.period, self.duty_factor)

    def check(self) -> None:
        """Refuse settings the gait layer does not support (ConfigError naming the key)."""
        if not (math.isfinite(self.force_ramp) and 0.0 <= self.force_ramp <= MAX_FORCE_RAMP_S):
            raise ConfigError("gait.force_ramp", self.force_ramp,
                              f"must lie in [0, {MAX_FORCE_RAMP_S:g}] s")
        if self.duty_factor is not None and not 0.0 < self.duty_factor <= 1.0:
            raise ConfigError("gait.duty_factor", self.duty_factor,
                              "must lie in (0, 1] (a stand ignores it)")
        check_gait(self.kind, self.period, self.schedule.duty_factor, self.speed,
                   self.step_height)
        if self.velocity:
            if self.speed != 0.0:
                raise ConfigError("gait.velocity", "[...]", "give either gait.speed or "
                                  f"gait.velocity, not both (gait.speed = {self.speed})")
            if not self.walking:
                raise ConfigError("gait.velocity", "[...]", "a stand cannot follow a velocity "
                                  "command (its feet stay down): use a trot or a crawl")
            check_keyframes(self.velocity)
            for i, frame in enumerate(self.velocity):
                step = math.hypot(frame.forward, frame.lateral) * self.period
                if step > MAX_STEP_LENGTH_M:
                    raise ConfigError(f"gait.velocity[{i}]", frame,
                                      f"with a {self.period} s cycle makes steps of {step:.2f}"
                                      f" m, more than {MAX_STEP_LENGTH_M} m (shorten "
                                      "gait.period)")
        self._check_switches()
        if self.force_ramp > 0.0:
            schedules = [("gait", self.kind, self.schedule)] + [
                (f"gait.switch[{i}]", sw.kind, self.schedule_of(sw))
                for i, sw in enumerate(self.switch)]
            for key, kind, schedule in schedules:
                if kind == "stand":
                    continue
                # at its least duty a gait's contact switches coincide; ramps of T need a
                # landing foot to ramp in while the next to lift ramps out, (duty - least)
                # x period >= T (measured: a ramped crawl at duty 0.75 drifts 28 mm off
                # its path, at 0.8 no more than unramped)
                overlap = (schedule.duty_factor - MIN_DUTY[kind]) * schedule.period
                if overlap < self.force_ramp - 1e-12:
                    what = ("both pairs of its trot stand together" if kind == "trot" else
                            "a landing foot and the next to lift stand together in its "
                            "crawl")
                    raise ConfigError("gait.force_ramp", self.force_ramp,
                                      f"is longer than the {overlap:.3g} s {what} ({key}: "
                                      f"(duty - {MIN_DUTY[kind]}) x period): one would "
                                      "ramp out before the other ramped in, leaving the "
                                      "trunk on too few feet; raise its duty_factor")
        self.mpc.check()

    def schedule_of(self, switch: GaitSwitch) -> Gait:
        """The contact schedule a switch starts."""
        return gait(switch.kind, self.period if switch.period is None else switch.period,
                    switch.duty_factor)

    def _check_switches(self) -> None:
        previous = self.start_time
        for i, switch in enumerate(self.switch):
            key = f"gait.switch[{i}]"
            if switch.kind not in GAITS:
                raise ConfigError(f"{key}.kind", switch.kind, f"must be one of {GAITS}")
            if not (math.isfinite(switch.time) and switch.time > previous):
                raise ConfigError(f"{key}.time", switch.time, "must come after gait.start_time "
                                  f"and the switch before ({previous:g} s)")
            previous = switch.time
            period = self.period if switch.period is None else switch.period
            try:
                check_gait(switch.kind, period, self.schedule_of(switch).duty_factor, 0.0,
                           self.step_height)
            except ConfigError as exc:  # name the switch's own key
                field_name = exc.key.rpartition(".")[2]
                raise ConfigError(f"{key}.{field_name}", exc.value, exc.reason) from None
        for start, end in self.stands():
            twist = [self.path.twist(start)] + [self.path.twist(k.time) for k in
                                                  self.keyframes if start < k.time < end]
            if math.isfinite(end):
                twist.append(self.path.twist(end, before=True))
            if any(any(component != 0.0 for component in value) for value in twist):
                raise ConfigError("gait.velocity", "[...]", f"the trunk is commanded to move "
                                  f"while a stand holds the feet down ({start:g} to {end:g} s):"
                                  " bring the command to zero before a switch to a stand "
                                  "(gait.speed holds its speed for good: use gait.velocity)")

    def stands(self) -> list[tuple[float, float]]:
        """The windows [start, end) [s] in which a stand holds the feet down: before
        ``start_time``, and from each switch to a stand to the next switch (or forever)."""
        kinds = [(0.0, "stand"), (self.start_time, self.kind)] + [
            (s.time, s.kind) for s in self.switch]
        return [(time, end) for (time, kind), (end, _) in
                zip(kinds, kinds[1:] + [(math.inf, "")], strict=True)
                if kind == "stand" and end > time]

    @property
    def keyframes(self) -> tuple[VelocityKeyframe, ...]:
        """The velocity command: ``velocity``, or ``speed`` from ``start_time`` on."""
        if self.velocity:
            return tuple(self.velocity)
        if self.speed != 0.0 and self.kind != "stand":
            return (VelocityKeyframe(self.start_time, forward=self.speed),)
        return ()

    @cached_property
    def path(self) -> TrunkPath:
        """The trunk path the command integrates to (start heading frame)."""
        return TrunkPath(self.keyframes)

    @property
    def walking(self) -> bool:
        """True when some foot ever leaves the ground."""
        return self.kind != "stand" or any(s.kind != "stand" for s in self.switch)

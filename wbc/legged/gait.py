"""The gait layer: which feet stand when, where a swing foot lands, and how it gets there.

Three small pieces, each a pure function of time and state (no robot model):

* :class:`Gait` -- a periodic contact schedule. Foot i is in stance while its phase
  ``(t / period + offset_i) mod 1`` is below ``duty_factor``; ``stand`` (duty 1), ``trot``
  (diagonal pairs half a cycle apart) and ``crawl`` (one foot at a time) are the same class
  with other numbers (:func:`gait`).
* :func:`raibert_touchdown` -- where a swing foot should land: under its nominal position
  at the middle of its next stance, plus a velocity-error correction (Raibert's heuristic)
  and a turn's centripetal term.
* :class:`SwingTrajectory` -- lift-off to touchdown in a given time: a minimum-jerk blend
  of the two points plus a vertical bump of height ``step_height``, with zero velocity and
  acceleration at both ends (so a contact switch asks for no jump in acceleration).

Units: seconds, metres, world frame (z up). Limits a user can set are checked by
:func:`check_gait` with the scenario key named.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.errors import ConfigError
from wbc.legged.velocity import MAX_SPEED_M_S

GAITS = ("stand", "trot", "crawl")
PERIOD_RANGE_S = (0.2, 2.0)
"""Gait cycle periods the layer supports [s]."""
MAX_STEP_LENGTH_M = 0.3
"""Largest distance a foot may travel in one swing [m] (speed x cycle period)."""
STEP_HEIGHT_RANGE_M = (0.02, 0.2)
"""Swing apex heights above the lift-off/touchdown line [m]."""
MIN_DUTY = {"stand": 1.0, "trot": 0.5, "crawl": 0.75}
"""Smallest duty factor that keeps each gait's support (2 feet for trot, 3 for crawl)."""


@dataclass(frozen=True)
class Gait:
    """A periodic contact schedule for n feet.

    Attributes:
        period: one gait cycle [s].
        duty_factor: fraction of the cycle each foot is in stance, in (0, 1].
        offsets: phase offset of each foot, in [0, 1) (foot order of the robot's contacts).
    """

    period: float
    duty_factor: float
    offsets: tuple[float, ...]

    def phase(self, t: float) -> np.ndarray:
        """Each foot's phase in [0, 1) at time t [s]; stance is phase < duty_factor."""
        return np.mod(t / self.period + np.asarray(self.offsets), 1.0)

    def phases(self, t: float) -> list[float]:
        """:meth:`phase` at one time, as Python floats (the same numbers): for the per-tick
        code, where four feet cost less than numpy's per-call overhead."""
        base = t / self.period
        return [(base + offset) % 1.0 for offset in self.offsets]

    def in_stance(self, t: float) -> np.ndarray:
        """Which feet are in stance at time t (bool, one per foot)."""
        return self.stance_of(self.phase(t))

    def stance_of(self, phase: np.ndarray) -> np.ndarray:
        """Which feet are in stance at the phases ``phase`` (:meth:`phase`; bool)."""
        if self.duty_factor >= 1.0:
            return np.ones(len(self.offsets), dtype=bool)
        return phase < self.duty_factor

    @property
    def stance_time(self) -> float:
        """How long each stance lasts [s]."""
        return self.duty_factor * self.period

    @property
    def swing_time(self) -> float:
        """How long each swing lasts [s] (0 for standing)."""
        return (1.0 - self.duty_factor) * self.period

    def swing_progress(self, t: float) -> np.ndarray:
        """For each foot: the fraction of its current swing done, in [0, 1) (NaN in stance)."""
        return self.progress_of(self.phase(t))

    def progress_of(self, phase: np.ndarray) -> np.ndarray:
        """:meth:`swing_progress` at the phases ``phase`` (:meth:`phase`)."""
        if self.duty_factor >= 1.0:
            return np.full(len(self.offsets), np.nan)
        progress = (phase - self.duty_factor) / (1.0 - self.duty_factor)
        return np.where(phase >= self.duty_factor, progress, np.nan)


def gait(kind: str, period: float, duty_factor: float | None = None,
         feet: int = 4) -> Gait:
    """A named gait for a quadruped with feet ordered FL, FR, RL, RR.

    ``trot``: FL+RR and FR+RL half a cycle apart (duty 0.5 by default); ``crawl``: one
    foot at a time in the order RL, FL, RR, FR (duty 0.75); ``stand``: all feet down.
    """
    if feet != 4:
        raise ConfigError("gait.kind", kind, f"the named gaits are for 4 feet, not {feet}")
    if kind == "stand":
        return Gait(period, 1.0, (0.0, 0.0, 0.0, 0.0))
    if kind == "trot":
        return Gait(period, 0.5 if duty_factor is None else duty_factor, (0.0, 0.5, 0.5, 0.0))
    if kind == "crawl":
        # phase offsets so that the feet lift off in the order RL, FL, RR, FR
        return Gait(period, 0.75 if duty_factor is None else duty_factor,
                    (0.5, 0.0, 0.75, 0.25))  # lift-offs at 0.25, 0.75, 0, 0.5 of a cycle
    raise ConfigError("gait.kind", kind, f"must be one of {GAITS}")


def check_gait(kind: str, period: float, duty_factor: float, speed: float,
               step_height: float) -> None:
    """Reject gait settings outside what the layer supports (ConfigError names the key)."""
    if kind not in GAITS:
        raise ConfigError("gait.kind", kind, f"must be one of {GAITS}")
    lo, hi = PERIOD_RANGE_S
    if not lo <= period <= hi:
        raise ConfigError("gait.period", period, f"must lie in [{lo}, {hi}] s")
    if not MIN_DUTY[kind] <= duty_factor <= 1.0:
        raise ConfigError("gait.duty_factor", duty_factor,
                          f"must lie in [{MIN_DUTY[kind]}, 1] for a {kind} (fewer feet "
                          "would hold the trunk)")
    if abs(speed) > MAX_SPEED_M_S:
        raise ConfigError("gait.speed", speed, f"must satisfy |speed| <= {MAX_SPEED_M_S} m/s")
    if kind != "stand" and abs(speed) * period > MAX_STEP_LENGTH_M:
        raise ConfigError("gait.speed", speed,
                          f"with a {period} s cycle makes steps of {abs(speed) * period:.2f} m,"
                          f" more than {MAX_STEP_LENGTH_M} m (shorten gait.period)")
    lo, hi = STEP_HEIGHT_RANGE_M
    if not lo <= step_height <= hi:  # a stand's is unused, but it must still make sense
        raise ConfigError("gait.step_height", step_height, f"must lie in [{lo}, {hi}] m")


def raibert_touchdown(hip_xy: np.ndarray, trunk_velocity: np.ndarray,
                      command_velocity: np.ndarray, gain: float = 0.03,
                      height: float = 0.0, yaw_rate: float = 0.0) -> np.ndarray:
    """Touchdown point (x, y) [m, world] of a swing foot.

    ``hip_xy`` is where the foot's nominal position will be at the middle of its next
    stance for a trunk on its reference path (the caller moves it along the path); the
    foot lands there, corrected by ``gain`` [s] times the velocity error (a trunk moving
    faster than commanded steps further ahead: Raibert's heuristic) and, on a turn, by the
    centripetal term (height / 2 g) v x omega of the commanded yaw rate [rad/s] at trunk
    ``height`` [m] (the capture-point step of Di Carlo et al. 2018).
    """
    velocity = np.asarray(trunk_velocity, float)
    out = np.asarray(hip_xy, float) + gain * (velocity - np.asarray(command_velocity, float))
    if yaw_rate != 0.0:  # v x (0, 0, w) = (v_y w, -v_x w)
        out = out + (0.5 * height / 9.81 * yaw_rate) * np.array([velocity[1], -velocity[0]])
    return out


@dataclass(frozen=True)
class SwingTrajectory:
    """A swing foot from ``start`` to ``end`` (3-D, world [m]) over ``duration`` [s].

    p(s) = start + (end - start) m(s) + z_hat step_height 64 s^3 (1 - s)^3, with s = t /
    duration and m the minimum-jerk blend 10 s^3 - 15 s^4 + 6 s^5: position, velocity
    and acceleration are continuous, and velocity and acceleration vanish at both ends.
    """

    start: np.ndarray
    end: np.ndarray
    duration: float
    step_height: float

    def __post_init__(self) -> None:
        start = np.asarray(self.start, float)
        object.__setattr__(self, "_start", start)
        # the two directions the profile moves along: end - start, and up
        object.__setattr__(self, "_directions", np.array(
            [np.asarray(self.end, float) - start, [0.0, 0.0, self.step_height]]))
        object.__setattr__(self, "_start_floats", start.tolist())
        object.__setattr__(self, "_direction_floats", self._directions.tolist())

    def _profile(self, t: float) -> tuple[float, float, float, float, float, float]:
        """(blend, bump) and their first and second time derivatives at time t since
        lift-off (clamped to the swing): p = start + blend (end - start) + bump z_hat h."""
        s = min(max(t / self.duration, 0.0), 1.0)
        d = self.duration
        r = 1.0 - s
        return (s**3 * (10.0 - 15.0 * s + 6.0 * s * s), 64.0 * s**3 * r**3,
                30.0 * s * s * r * r / d, 192.0 * s * s * r * r * (1.0 - 2.0 * s) / d,
                60.0 * s * r * (1.0 - 2.0 * s) / (d * d),
                384.0 * s * r * (1.0 - 5.0 * s + 5.0 * s * s) / (d * d))

    def at(self, t: float) -> np.ndarray:
        """Position [m], velocity [m/s] and acceleration [m/s^2] at time t since lift-off
        (clamped to the swing): the rows of a (3, 3) array, so ``p, v, a = swing.at(t)``."""
        # per row (p, v, a): the minimum-jerk blend's and the bump's derivative
        out = np.reshape(self._profile(t), (3, 2)).dot(self._directions)
        out[0] += self._start
        return out

    def target(self, t: float, position: list[float], velocity: list[float], kp: float,
               kd: float) -> np.ndarray:
        """The swing foot's desired acceleration (3,) [m/s^2] at time t since lift-off for
        a foot at ``position`` [m] moving at ``velocity`` [m/s] (three floats each):
        a_ref + kp (p_ref - p) + kd (v_ref - v), with :meth:`at`'s profile, in Python
        floats (the tick's hot path: numpy's per-call cost exceeds the arithmetic)."""
        blend, bump, blend_v, bump_v, blend_a, bump_a = self._profile(t)
        start, (travel, up) = self._start_floats, self._direction_floats
        out = np.empty(3)
        for j in range(3):
            p_ref = blend * travel[j] + bump * up[j] + start[j]
            v_ref = blend_v * travel[j] + bump_v * up[j]
            a_ref = blend_a * travel[j] + bump_a * up[j]
            out[j] = a_ref + kp * (p_ref - position[j]) + kd * (v_ref - velocity[j])
        return out

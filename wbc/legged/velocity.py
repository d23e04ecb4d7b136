"""Velocity commands of a walking robot and the planar trunk path they integrate to.

A user commands the trunk's twist in its heading frame: ``forward`` and ``lateral`` speed
[m/s] and ``yaw_rate`` [rad/s], as keyframes in time (``[[gait.velocity]]``). Before the
first keyframe the command is zero; between keyframes it is linear in time (a ramp); after
the last it holds. Two keyframes at one time make a step.

:class:`TrunkPath` integrates that command to the trunk reference's planar path, in the
heading frame the trunk starts in (origin at the trunk's start position, x along its start
heading)::

    psi(t) = int_0^t yaw_rate,      (x, y)(t) = int_0^t Rz(psi) (forward, lateral)

exactly: the heading is a piecewise quadratic, the position is closed form where the twist
is constant (an arc, or a line) and a Gauss-Legendre quadrature on a fine grid where it
ramps (a few ulp from the exact integral; tested against an ODE solver). The path is a pure
function of time, so a trunk pushed off it is brought back to it, and the commanded
distance and heading are those of the path.

Units: seconds, metres, radians.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from robots.errors import ConfigError

MAX_SPEED_M_S = 1.5
"""Largest commanded planar trunk speed [m/s]."""
MAX_YAW_RATE = 2.0
"""Largest commanded yaw rate [rad/s]."""
GRID_S = 0.02
"""Node spacing of the ramps' quadrature grid [s]."""
_GAUSS_NODES, _GAUSS_WEIGHTS = (tuple(float(x) for x in a)
                                for a in np.polynomial.legendre.leggauss(8))


@dataclass(frozen=True)
class VelocityKeyframe:
    """One ``[[gait.velocity]]`` entry: the commanded trunk twist at ``time``.

    Attributes:
        time: when the trunk's twist is this [s].
        forward: speed along the trunk's heading [m/s].
        lateral: speed to the trunk's left [m/s].
        yaw_rate: turning rate about the vertical, counter-clockwise [rad/s].
    """

    time: float
    forward: float = 0.0
    lateral: float = 0.0
    yaw_rate: float = 0.0


@dataclass(frozen=True, slots=True)
class PathPoint:
    """The path at one instant, in the start heading frame.

    Attributes:
        x, y: position [m]. yaw: heading [rad] (0 at the start).
        vx, vy: velocity [m/s]. yaw_rate: [rad/s].
        ax, ay: acceleration [m/s^2] (classical). yaw_acceleration: [rad/s^2].
    """

    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    yaw_rate: float
    ax: float
    ay: float
    yaw_acceleration: float


def check_keyframes(keyframes: tuple[VelocityKeyframe, ...] | list[VelocityKeyframe]) -> None:
    """Refuse a schedule the path cannot follow (ConfigError naming the entry)."""
    previous = -math.inf
    for i, frame in enumerate(keyframes):
        key = f"gait.velocity[{i}]"
        values = (frame.time, frame.forward, frame.lateral, frame.yaw_rate)
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(key, frame, "every entry must be a finite number")
        if frame.time < 0.0 or frame.time < previous:
            raise ConfigError(f"{key}.time", frame.time,
                              "must be >= 0 and no earlier than the entry before")
        previous = frame.time
        speed = math.hypot(frame.forward, frame.lateral)
        if speed > MAX_SPEED_M_S:
            raise ConfigError(key, frame, f"a planar speed of {speed:.3g} m/s is above "
                              f"{MAX_SPEED_M_S} m/s")
        if abs(frame.yaw_rate) > MAX_YAW_RATE:
            raise ConfigError(f"{key}.yaw_rate", frame.yaw_rate,
                              f"must satisfy |yaw_rate| <= {MAX_YAW_RATE} rad/s")


@dataclass(frozen=True)
class _Segment:
    """The command on [start, end): twist = rate0 + slope (t - start), and the path's state
    at ``start``; ramps carry their quadrature grid (cumulative positions at nodes)."""

    start: float
    end: float
    twist: tuple[float, float, float]  # forward, lateral, yaw rate at start
    slope: tuple[float, float, float]  # their rates of change [1/s]
    origin: tuple[float, float, float]  # x, y, yaw at start
    nodes: tuple[tuple[float, float], ...] = ()  # (x, y) at start + k GRID_S (ramps)
    constant: bool = field(init=False)  # the twist holds over the segment
    clock: float = field(init=False)  # where tau = t - clock counts from (0 before the first)

    def __post_init__(self) -> None:
        object.__setattr__(self, "constant", self.slope == (0.0, 0.0, 0.0))
        object.__setattr__(self, "clock", self.start if self.start > -math.inf else 0.0)


class TrunkPath:
    """The planar path of a velocity schedule (see the module docstring).

    Args:
        keyframes: the schedule, times non-decreasing (:func:`check_keyframes`).
    """

    def __init__(self, keyframes: tuple[VelocityKeyframe, ...] | list[VelocityKeyframe]
                 ) -> None:
        check_keyframes(keyframes)
        self.keyframes = tuple(keyframes)
        self.turns = any(frame.yaw_rate != 0.0 for frame in self.keyframes)
        """True when the heading ever changes."""
        self.moves = any(frame.forward or frame.lateral or frame.yaw_rate
                         for frame in self.keyframes)
        """True when the trunk ever leaves its start pose."""
        segments = [_Segment(-math.inf, self.keyframes[0].time if self.keyframes else
                             math.inf, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))]
        for i, frame in enumerate(self.keyframes):
            following = self.keyframes[i + 1] if i + 1 < len(self.keyframes) else None
            twist = (frame.forward, frame.lateral, frame.yaw_rate)
            end = following.time if following is not None else math.inf
            if following is not None and end > frame.time:
                span = end - frame.time
                slope = tuple((b - a) / span for a, b in zip(
                    twist, (following.forward, following.lateral, following.yaw_rate),
                    strict=True))
            else:
                slope = (0.0, 0.0, 0.0)
            if end == frame.time:  # a step: this keyframe holds for no time
                continue
            origin = self._end_of(segments[-1], frame.time)
            segment = _Segment(frame.time, end, twist, slope, origin)
            if not segment.constant:
                segment = _Segment(frame.time, end, twist, slope, origin,
                                   self._grid(segment))
            segments.append(segment)
        self._segments = tuple(segments)
        self._starts = [segment.start for segment in segments]

    def at(self, t: float) -> PathPoint:
        """The path at time t [s]."""
        return PathPoint(*self.state(t))

    def state(self, t: float) -> tuple[float, ...]:
        """:meth:`at` as a plain tuple, in :class:`PathPoint`'s field order (what the
        per-tick code reads: no object built)."""
        return _evaluate(self._segments[bisect.bisect_right(self._starts, t) - 1], t)

    def twist(self, t: float, before: bool = False) -> tuple[float, float, float]:
        """The commanded (forward, lateral, yaw rate) at time t [s, m/s, rad/s]; with
        ``before``, its limit from the left (the value just before a step at t)."""
        find = bisect.bisect_left if before else bisect.bisect_right
        segment = self._segments[max(find(self._starts, t) - 1, 0)]
        tau = t - segment.clock
        return tuple(a + b * tau for a, b in zip(segment.twist, segment.slope, strict=True))

    def _grid(self, segment: _Segment) -> tuple[tuple[float, float], ...]:
        """Cumulative (x, y) at the ramp's nodes start + k GRID_S, up to its end."""
        count = max(int(math.ceil((segment.end - segment.start) / GRID_S)), 1)
        x, y = segment.origin[0], segment.origin[1]
        nodes = [(x, y)]
        for k in range(count - 1):
            dx, dy = _quadrature(segment, k * GRID_S, (k + 1) * GRID_S)
            x, y = x + dx, y + dy
            nodes.append((x, y))
        return tuple(nodes)

    def _end_of(self, segment: _Segment, t: float) -> tuple[float, float, float]:
        """(x, y, yaw) at time t, the end of ``segment`` (before the next is built)."""
        if segment.start == -math.inf:
            return segment.origin
        x, y, yaw = _evaluate(segment, t)[:3]
        return x, y, yaw


class PlacedPath:
    """A :class:`TrunkPath` placed in the world where the trunk starts: its start heading
    frame at ``(x0, y0)`` [m] with heading ``yaw0`` [rad] (world frame, z up).

    :meth:`at` gives the path's point in world coordinates (``yaw`` the world heading:
    ``yaw0`` plus the path's turn since the start).
    """

    def __init__(self, path: TrunkPath, x0: float, y0: float, yaw0: float) -> None:
        self.path, self.x0, self.y0, self.yaw0 = path, float(x0), float(y0), float(yaw0)
        self._c, self._s = math.cos(self.yaw0), math.sin(self.yaw0)

    def at(self, t: float) -> PathPoint:
        """The path at time t [s], world frame."""
        x, y, vx, vy, ax, ay, turn, w, dw = self.planar(t)
        return PathPoint(x, y, self.yaw0 + turn, vx, vy, w, ax, ay, dw)

    def planar(self, t: float) -> tuple[float, ...]:
        """The path at time t [s] as a tuple: (x, y [m], vx, vy [m/s], ax, ay [m/s^2],
        world; turn [rad], yaw rate [rad/s], yaw acceleration [rad/s^2]), ``turn`` the
        path's heading since the start (the world heading less ``yaw0``): the order the
        trunk PD reads (``path9`` of ``wbc/legged/native/trunk_pd.hpp``)."""
        # (in Python floats: a numpy scalar t would make each operation ~10x dearer)
        x, y, turn, vx, vy, w, ax, ay, dw = self.path.state(float(t))
        c, s = self._c, self._s
        return (self.x0 + (c * x - s * y), self.y0 + (s * x + c * y),
                c * vx - s * vy, s * vx + c * vy, c * ax - s * ay, s * ax + c * ay, turn, w, dw)


def _evaluate(segment: _Segment, t: float) -> tuple[float, ...]:
    """The path at time t on ``segment`` (t within it), in :class:`PathPoint`'s order."""
    tau = t - segment.clock
    (vx0, vy0, w0), (dvx, dvy, dw) = segment.twist, segment.slope
    x0, y0, yaw0 = segment.origin
    w = w0 + dw * tau
    yaw = yaw0 + w0 * tau + 0.5 * dw * tau * tau
    vx, vy = vx0 + dvx * tau, vy0 + dvy * tau
    if segment.constant:
        x, y = _arc(x0, y0, yaw0, vx0, vy0, w0, tau)
    else:
        node = min(int(tau / GRID_S), len(segment.nodes) - 1)
        x, y = segment.nodes[node]
        dx, dy = _quadrature(segment, node * GRID_S, tau)
        x, y = x + dx, y + dy
    c, s = math.cos(yaw), math.sin(yaw)
    # world acceleration: Rz (dv + w z x v), dv and v in the heading frame
    ax_h, ay_h = dvx - w * vy, dvy + w * vx
    return (x, y, yaw, c * vx - s * vy, s * vx + c * vy, w,
            c * ax_h - s * ay_h, s * ax_h + c * ay_h, dw)


def _arc(x0: float, y0: float, yaw0: float, vx: float, vy: float, w: float,
         tau: float) -> tuple[float, float]:
    """Position after tau [s] at the constant twist (vx, vy, w) from (x0, y0, yaw0):
    int cos(psi) = tau cos(mid) sinc, int sin(psi) = tau sin(mid) sinc, with mid the
    heading half-way and sinc = sin(w tau / 2) / (w tau / 2) (exact, and stable as w
    goes to 0)."""
    half = 0.5 * w * tau
    sinc = math.sin(half) / half if half != 0.0 else 1.0
    mid = yaw0 + half
    along, across = tau * math.cos(mid) * sinc, tau * math.sin(mid) * sinc
    # int Rz(psi) (vx, vy) = (vx int cos - vy int sin, vx int sin + vy int cos)
    return x0 + (vx * along - vy * across), y0 + (vx * across + vy * along)


def _quadrature(segment: _Segment, a: float, b: float) -> tuple[float, float]:
    """int_a^b Rz(psi(tau)) (vx, vy)(tau) dtau on a ramp (tau from its start)."""
    (vx0, vy0, w0), (dvx, dvy, dw) = segment.twist, segment.slope
    yaw0 = segment.origin[2]
    half, centre = 0.5 * (b - a), 0.5 * (a + b)
    x = y = 0.0
    for node, weight in zip(_GAUSS_NODES, _GAUSS_WEIGHTS, strict=True):
        tau = centre + half * node
        yaw = yaw0 + w0 * tau + 0.5 * dw * tau * tau
        vx, vy = vx0 + dvx * tau, vy0 + dvy * tau
        c, s = math.cos(yaw), math.sin(yaw)
        x += weight * (c * vx - s * vy)
        y += weight * (s * vx + c * vy)
    return half * x, half * y

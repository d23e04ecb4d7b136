"""The ground a legged robot stands on: a height function z = h(x, y) with its normal.

One :class:`Ground` object serves both contact plants (where a foot touches, how deep, in
which frame its friction cone lies) and the controller (where a foothold lands, which
normal its friction pyramid takes, how the trunk's reference follows the ground). A
controller that knows the ground knows it exactly (a given height map); the friction
coefficient is the one thing the plant and the controller may disagree on.

Kinds (:class:`TerrainSpec`, the ``[terrain]`` table of a scenario file):

* ``flat``: z = 0 everywhere (the plants' own code path, bit for bit the old ground).
* ``slope``: flat for x < ``start``, then the plane z = tan(pitch) x + tan(roll) y,
  the gradient ramped in over ``blend`` metres with a smoothstep so the ground has no
  kink (its curvature stays below tan(pitch) * 1.5 / blend).
* ``bumps``: a random smooth height field, a sum of 24 plane waves of wavelengths
  0.7-1.4 x ``wavelength`` in random directions (``seed``), scaled so that its largest
  deviation on a 401 x 241 grid over ``extent`` is ``amplitude`` (a finer look finds it
  within 0.1 %), faded in over ``blend`` after ``start``.
* ``steps``: ``count`` steps of rise ``amplitude`` and run ``wavelength`` along +x from
  ``start``, each edge a smoothstep ``edge`` wide (a rounded step; a negative rise goes down).

Every kind is C1 in (x, y), so its normal is defined everywhere. A ground point is
``(x, y, h(x, y))``; its normal ``n = (-h_x, -h_y, 1) / |.|``; its contact frame
:meth:`Ground.frame` has z along n and x along the world x projected onto the tangent
plane, so on flat ground the frame is the world's.

Units: m, rad (the spec's angles in degrees), world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robots.errors import ConfigError

KINDS = ("flat", "slope", "bumps", "steps")
"""The ground shapes :func:`make_ground` builds."""

_WAVES = 24
"""Plane waves in a ``bumps`` height field."""
MAX_SLOPE_DEG = 45.0
"""|pitch_deg|, |roll_deg| above this are refused."""
MAX_HEIGHT_M = 0.5
"""|amplitude| above this [m] is refused (a step, not a wall)."""
MAX_LENGTH_M = 100.0
"""Largest ``blend``, ``wavelength``, ``edge`` and ``resolution`` [m]."""
MAX_GRID = 4_000_000
"""Largest number of height-field samples (``extent`` / ``resolution``)."""


@dataclass(frozen=True)
class TerrainSpec:
    """``[terrain]``: the ground's shape (module docstring).

    Attributes:
        kind: ``"flat"``, ``"slope"``, ``"bumps"`` or ``"steps"``.
        start: x where the shaped ground begins; flat (z = 0) before [m].
        blend: length over which a slope's gradient, or the bumps, fade in [m].
        pitch_deg: a slope's angle rising along +x [deg].
        roll_deg: a slope's angle rising along +y [deg].
        amplitude: bumps: largest |z| over ``extent``; steps: each step's rise [m].
        wavelength: bumps: the waves' mean wavelength; steps: each step's run [m].
        edge: width of a step's rounded edge [m].
        count: number of steps.
        seed: random seed of the bumps.
        extent: [x_min, x_max, y_min, y_max] of the mapped ground [m]: the MuJoCo plant's
            height field and the bumps' scaling cover it (outside, the ground continues).
        resolution: the MuJoCo height field's grid spacing [m].
    """

    kind: str = "flat"
    start: float = 0.8
    blend: float = 0.6
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    amplitude: float = 0.05
    wavelength: float = 0.8
    edge: float = 0.05
    count: int = 4
    seed: int = 0
    extent: list[float] = field(default_factory=lambda: [-2.0, 8.0, -3.0, 3.0])
    resolution: float = 0.02

    def check(self) -> None:
        """Refuse a shape this module cannot build (ConfigError naming the key)."""
        if self.kind not in KINDS:
            raise ConfigError("terrain.kind", self.kind, f"must be one of {', '.join(KINDS)}")
        for name in ("blend", "wavelength", "edge", "resolution"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value <= MAX_LENGTH_M):
                raise ConfigError(f"terrain.{name}", value,
                                  f"must lie in (0, {MAX_LENGTH_M:g}] m")
        for name in ("pitch_deg", "roll_deg"):
            value = getattr(self, name)
            if not abs(value) <= MAX_SLOPE_DEG:
                raise ConfigError(f"terrain.{name}", value,
                                  f"must lie in [-{MAX_SLOPE_DEG:g}, {MAX_SLOPE_DEG:g}] deg")
        if not abs(self.amplitude) <= MAX_HEIGHT_M:
            raise ConfigError("terrain.amplitude", self.amplitude,
                              f"must lie in [-{MAX_HEIGHT_M:g}, {MAX_HEIGHT_M:g}] m")
        if not math.isfinite(self.start) or abs(self.start) > 1e4:
            raise ConfigError("terrain.start", self.start, "must lie in [-1e4, 1e4] m")
        if not 1 <= self.count <= 100:
            raise ConfigError("terrain.count", self.count, "must lie in [1, 100]")
        if not 0 <= self.seed < 2**63:
            raise ConfigError("terrain.seed", self.seed, "must lie in [0, 2**63 - 1]")
        e = self.extent
        if (len(e) != 4 or not all(math.isfinite(v) and abs(v) <= 1e4 for v in e)
                or not (e[0] < e[1] and e[2] < e[3])):
            raise ConfigError("terrain.extent", e, "must be [x_min, x_max, y_min, y_max] "
                              "with x_min < x_max, y_min < y_max, each within 1e4 m")
        samples = ((e[1] - e[0]) / self.resolution + 1) * ((e[3] - e[2]) / self.resolution + 1)
        if samples > MAX_GRID:
            raise ConfigError("terrain.resolution", self.resolution,
                              f"makes {samples:.3g} height-field samples over terrain.extent "
                              f"(at most {MAX_GRID:.0e}): coarsen it or shrink the extent")


def smoothstep(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(S(u), S'(u)) of S = 3u^2 - 2u^3 on [0, 1], 0 below and 1 above."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)


class Ground:
    """A height function with its gradient (subclasses implement :meth:`height_gradient`).

    Attributes:
        flat: True only for the plane z = 0 (the plants keep their flat-ground path).
    """

    flat = False

    def height_gradient(self, x: np.ndarray, y: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(h, h_x, h_y) at the points (x, y) [m, -, -] (any equal shapes)."""
        raise NotImplementedError

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """h(x, y) [m]."""
        return self.height_gradient(np.asarray(x, float), np.asarray(y, float))[0]

    def normal(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Unit normals (..., 3) at (x, y), pointing up."""
        _, hx, hy = self.height_gradient(np.asarray(x, float), np.asarray(y, float))
        return _normal(hx, hy)

    def frame(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Contact frames (..., 3, 3): columns (t1, t2, n), n the normal, t1 the world x
        projected onto the tangent plane; the identity on flat ground."""
        return frame_of_normal(self.normal(x, y))

    def closest_point(self, centre: np.ndarray, iterations: int = 20
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(points (n, 3), normals (n, 3), signed distances (n,)) of the ground points
        nearest the points ``centre`` (n, 3) [m], negative below the ground.

        Gauss-Newton on |c - (x, y, h(x, y))|^2 from the point below each centre, a step
        halved while it does not get nearer: exact in one step on a plane; elsewhere it
        converges to the nearest point for a centre nearer the ground than its radius of
        curvature there (a foot about to touch it), to a local one farther away."""
        c = np.asarray(centre, float)
        x, y = c[:, 0].copy(), c[:, 1].copy()
        h, hx, hy = self.height_gradient(x, y)
        cost = (h - c[:, 2]) ** 2
        for _ in range(iterations):
            rx, ry, rz = x - c[:, 0], y - c[:, 1], h - c[:, 2]
            # (J^T J) d = -J^T r with J = [[1, 0], [0, 1], [hx, hy]]
            gx, gy = rx + hx * rz, ry + hy * rz
            a, b, d = 1.0 + hx * hx, hx * hy, 1.0 + hy * hy
            det = a * d - b * b
            dx, dy = -(d * gx - b * gy) / det, -(a * gy - b * gx) / det
            if float(np.max(np.abs(dx) + np.abs(dy))) < 1e-13:
                break  # converged (a step this small only moves rounding)
            for _ in range(8):
                h_new, hx_new, hy_new = self.height_gradient(x + dx, y + dy)
                cost_new = (x + dx - c[:, 0]) ** 2 + (y + dy - c[:, 1]) ** 2 \
                    + (h_new - c[:, 2]) ** 2
                worse = cost_new > cost * (1.0 + 1e-12) + 1e-30  # (beyond rounding)
                if not worse.any():
                    break
                dx, dy = np.where(worse, 0.5 * dx, dx), np.where(worse, 0.5 * dy, dy)
            x, y, h, hx, hy, cost = x + dx, y + dy, h_new, hx_new, hy_new, cost_new
        points = np.stack([x, y, h], axis=-1)
        normals = _normal(hx, hy)
        distance = np.einsum("ij,ij->i", c - points, normals)
        return points, normals, distance


def shaped(ground: Ground | None) -> Ground | None:
    """``ground`` unless it is None or flat: what a user of the ground keeps, so that
    None means the plane z = 0 and its flat-ground code runs."""
    return None if ground is None or ground.flat else ground


def _normal(hx: np.ndarray, hy: np.ndarray) -> np.ndarray:
    n = np.stack([-hx, -hy, np.ones_like(hx)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def frame_of_normal(n: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) with columns (t1, t2, n): t1 = e_x projected onto the plane
    normal to ``n`` (..., 3) and normalized, t2 = n x t1 (needs n not along e_x)."""
    n = np.asarray(n, float)
    t1 = np.zeros_like(n)
    t1[..., 0] = 1.0
    t1 = t1 - n[..., :1] * n
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    t2 = np.cross(n, t1)
    return np.stack([t1, t2, n], axis=-1)


class Flat(Ground):
    """The plane z = 0."""

    flat = True

    def height_gradient(self, x, y):
        zero = np.zeros(np.broadcast(x, y).shape)
        return zero, zero.copy(), zero.copy()


@dataclass(frozen=True)
class Slope(Ground):
    """Flat before ``start``, then rising by tan(pitch) per m along x and tan(roll) per m
    along y, the gradient faded in by a smoothstep over ``blend`` [m, rad, m]."""

    start: float
    blend: float
    pitch: float
    roll: float

    def height_gradient(self, x, y):
        u = (x - self.start) / self.blend
        s, ds = smoothstep(u)
        uc = np.clip(u, 0.0, 1.0)
        ramp = np.where(u > 1.0, u - 0.5, uc**3 - 0.5 * uc**4)  # integral of S from 0
        tp, tr = math.tan(self.pitch), math.tan(self.roll)
        h = tp * self.blend * ramp + tr * y * s
        return h, tp * s + tr * y * ds / self.blend, tr * s


class Bumps(Ground):
    """A random sum of plane waves, faded in along x (module docstring)."""

    def __init__(self, start: float, blend: float, amplitude: float, wavelength: float,
                 seed: int, extent: list[float]) -> None:
        rng = np.random.default_rng(seed)
        angle = rng.uniform(0.0, 2.0 * np.pi, _WAVES)
        k = 2.0 * np.pi / (wavelength * rng.uniform(0.7, 1.4, _WAVES))
        self.kx, self.ky = k * np.cos(angle), k * np.sin(angle)
        self.phase = rng.uniform(0.0, 2.0 * np.pi, _WAVES)
        self.weight = rng.uniform(0.5, 1.0, _WAVES)
        self.start, self.blend = float(start), float(blend)
        x0, x1, y0, y1 = extent
        gx, gy = np.meshgrid(np.linspace(x0, x1, 401), np.linspace(y0, y1, 241))
        self.scale = 1.0
        peak = float(np.max(np.abs(self._waves(gx.ravel(), gy.ravel())[0])))
        self.scale = float(amplitude) / peak

    def _waves(self, x, y):
        arg = np.multiply.outer(x, self.kx) + np.multiply.outer(y, self.ky) + self.phase
        w = self.scale * self.weight
        return (np.cos(arg) @ w, -(np.sin(arg) @ (w * self.kx)),
                -(np.sin(arg) @ (w * self.ky)))

    def height_gradient(self, x, y):
        z, zx, zy = self._waves(x, y)
        s, ds = smoothstep((x - self.start) / self.blend)
        return s * z, s * zx + ds / self.blend * z, s * zy


@dataclass(frozen=True)
class Steps(Ground):
    """``count`` rounded steps of ``rise`` every ``run`` along +x from ``start`` [m]."""

    start: float
    rise: float
    run: float
    edge: float
    count: int

    def height_gradient(self, x, y):
        h = np.zeros(np.broadcast(x, y).shape)
        hx = np.zeros_like(h)
        for k in range(self.count):
            s, ds = smoothstep((x - self.start - k * self.run) / self.edge + 0.5)
            h = h + self.rise * s
            hx = hx + self.rise * ds / self.edge
        return h, hx, np.zeros_like(h)


def make_ground(spec: TerrainSpec) -> Ground:
    """The :class:`Ground` of ``spec``."""
    if spec.kind == "flat":
        return Flat()
    if spec.kind == "slope":
        return Slope(spec.start, spec.blend, math.radians(spec.pitch_deg),
                     math.radians(spec.roll_deg))
    if spec.kind == "bumps":
        return Bumps(spec.start, spec.blend, spec.amplitude, spec.wavelength, spec.seed,
                     spec.extent)
    if spec.kind == "steps":
        return Steps(spec.start, spec.amplitude, spec.wavelength, spec.edge, spec.count)
    raise ConfigError("terrain.kind", spec.kind, f"must be one of {', '.join(KINDS)}")


def height_grid(ground: Ground, extent: list[float], resolution: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x (nx,), y (ny,), h (ny, nx)): the ground sampled on a grid over ``extent``
    [x_min, x_max, y_min, y_max] at spacing about ``resolution`` [m] (rows along y)."""
    x0, x1, y0, y1 = extent
    x = np.linspace(x0, x1, max(2, int(round((x1 - x0) / resolution)) + 1))
    y = np.linspace(y0, y1, max(2, int(round((y1 - y0) / resolution)) + 1))
    gx, gy = np.meshgrid(x, y)
    return x, y, ground.height(gx, gy)

"""Footholds that keep a foot off the ground's edges (the legged layer's terrain check).

Raibert's touchdown point (:func:`~wbc.legged.gait.raibert_touchdown`) knows nothing of the
ground's shape: on steps it can put a foot on a riser's rounded edge, where the contact
normal tilts by up to 56 deg and the foot slides off or stalls the walk (the B1 + Z1 fell
at the third of three 5 cm steps that way). :func:`safe_foothold` moves such a touchdown
point along the foot's travel (or, for a foot travelling along a riser, across it) to the
nearest point where the ground under the foot is locally planar, the check a
blind-foothold controller with a height map makes. (Local planarity is a curvature test
too: ground curved with a radius under about 0.36 m within the footprint counts as
uneven.)

**Unevenness** of the ground at (x, y): the largest gap between the ground and its tangent
plane at (x, y) over a footprint of radius :data:`FOOTPRINT_RADIUS_M` (16 samples on two
circles), in metres. A plane of any pitch and roll has none. Along the built-in scenarios'
paths the slopes stay below 3.8 mm and the +-5 cm bumps below 4.2 mm
(``tests/test_footholds.py``), under :data:`FLATNESS_M`, so their footholds never move; a
5 cm rounded step is uneven within about 7 cm of its riser's middle.

Units: m, world frame.
"""

from __future__ import annotations

import math

import numpy as np

from robots.terrain import Ground

FOOTPRINT_RADIUS_M = 0.06
"""Radius of the ground a foothold must find planar [m]: a foot sphere's 4 cm plus 2 cm for
where the foot actually lands."""
FLATNESS_M = 0.005
"""Largest unevenness a foothold may have [m]."""
SEARCH_M = 0.10
"""How far along its travel a touchdown point may move, either way [m]."""
SEARCH_STEP_M = 0.01
"""Spacing of the candidate points along the travel [m]."""

_ANGLES = np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
_OFFSETS = np.concatenate([np.stack([np.cos(_ANGLES), np.sin(_ANGLES)], axis=-1) * r
                           for r in (FOOTPRINT_RADIUS_M, 0.5 * FOOTPRINT_RADIUS_M)])
"""The footprint's samples about its centre (16, 2) [m]."""
_STEPS = int(round(SEARCH_M / SEARCH_STEP_M))
_SHIFTS = np.array([0.0] + [s * k * SEARCH_STEP_M for k in range(1, _STEPS + 1)
                            for s in (1.0, -1.0)])
"""Candidate shifts along the travel, nearest first, forward before backward [m]."""


def unevenness(ground: Ground, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
    """The ground's largest gap from its tangent plane at (x, y) over the footprint [m]
    (any equal shapes)."""
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    h, hx, hy = ground.height_gradient(x, y)
    dx, dy = _OFFSETS[:, 0], _OFFSETS[:, 1]
    around = ground.height(x[..., None] + dx, y[..., None] + dy)
    plane = h[..., None] + hx[..., None] * dx + hy[..., None] * dy
    return np.max(np.abs(around - plane), axis=-1)


def safe_foothold(ground: Ground, x: float, y: float, travel_x: float, travel_y: float
                  ) -> tuple[float, float]:
    """The touchdown point (x, y) [m], itself when its :func:`unevenness` is at most
    :data:`FLATNESS_M`; else moved to the nearest candidate that is, every
    :data:`SEARCH_STEP_M` up to :data:`SEARCH_M` either way (forward first at equal
    distance) along the foot's horizontal travel (``travel_x``, ``travel_y``, any length),
    then, where none is, along the ground's slope at (x, y) (across a riser that the travel
    runs along); where no candidate is even, the least uneven of them all (the nearest
    within 0.1 mm of it). Only planarity is checked: a steep but planar spot (a long ramp's
    middle) is even."""
    best, best_value = (x, y), float(unevenness(ground, x, y))
    if best_value <= FLATNESS_M:
        return best
    directions = []
    norm = math.hypot(travel_x, travel_y)
    if norm > 1e-9:
        directions.append((travel_x / norm, travel_y / norm))
    _, hx, hy = ground.height_gradient(np.asarray(x, float), np.asarray(y, float))
    slope = math.hypot(float(hx), float(hy))
    if slope > 1e-9:
        directions.append((float(hx) / slope, float(hy) / slope))
    for ux, uy in directions:
        xs, ys = x + _SHIFTS[1:] * ux, y + _SHIFTS[1:] * uy
        values = unevenness(ground, xs, ys)
        even = values <= FLATNESS_M
        if even.any():
            k = int(np.argmax(even))
            return float(xs[k]), float(ys[k])
        k = int(np.argmax(values <= values.min() + 1e-4))  # the nearest within 0.1 mm of it
        if values[k] < best_value:
            best, best_value = (float(xs[k]), float(ys[k])), float(values[k])
    return best

"""The QP allocators of this layer by name (``qp_force``, ``qp_dynamics``); the whole-body
``qp_wbc`` sits above it (:mod:`wbc.wholebody`) and is named in :mod:`wbc.registry`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc.errors import AllocatorSpecError
from wbc.qp.allocators import QPAllocator
from wbc.qp.fixed_base import QPDynamicsAllocator, QPForceAllocator
from wbc.qp.solvers import DEFAULT_SOLVER

QP_ALLOCATOR_CLASSES: dict[str, type[QPAllocator]] = {
    "qp_force": QPForceAllocator,
    "qp_dynamics": QPDynamicsAllocator,
}
QP_ALLOCATORS = tuple(QP_ALLOCATOR_CLASSES)
"""Names of the built-in QP allocators."""


def make_qp_allocator(name: str, effort_limit: Sequence[float] | np.ndarray | None = None,
                      solver: str = DEFAULT_SOLVER, **options: object) -> QPAllocator:
    """Build ``"qp_force"`` or ``"qp_dynamics"`` (options go to the class)."""
    cls = QP_ALLOCATOR_CLASSES.get(name)
    if cls is None:
        raise AllocatorSpecError("controller.allocator", name,
                                 f"unknown QP allocator; use one of {QP_ALLOCATORS}")
    return cls(effort_limit, solver, **options)  # type: ignore[arg-type]

"""Allocators by name: ``jt``, the QP allocators of :mod:`wbc.qp`, or a dotted path.

A scenario file selects the allocation step with ``controller.allocator``:

* ``"jt"`` -- the paper's tau = J^T F (clipped to ``plant.effort_limit`` if given);
* ``"qp_force"`` / ``"qp_dynamics"`` -- the QP allocators (solver ``controller.qp_solver``);
* ``"package.module:ClassName"`` -- any class whose instances satisfy
  :class:`wbc.allocation.Allocator`, constructed with keyword arguments
  ``effort_limit`` and ``solver``.
"""

from __future__ import annotations

import importlib

import numpy as np

from wbc.allocation import Allocator, JacobianTranspose

BUILTIN_ALLOCATORS = ("jt", "qp_force", "qp_dynamics")


class AllocatorSpecError(ValueError):
    """``controller.allocator`` or ``controller.qp_solver`` names nothing usable."""

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field, self.value, self.reason = field, value, reason
        super().__init__(f"{field} = {value!r}: {reason}")


def make_allocator(name: str, effort_limit: np.ndarray | None, solver: str = "proxsuite"
                   ) -> Allocator:
    """Build the allocator called ``name`` (see module docstring)."""
    if name == "jt":
        return JacobianTranspose(effort_limit)
    if name in ("qp_force", "qp_dynamics"):
        try:
            from wbc import qp
        except ImportError as exc:  # pragma: no cover - depends on installation
            raise AllocatorSpecError("controller.allocator", name,
                                     f"needs the QP extras (pip install 'l1wbc[qp]'): {exc}"
                                     ) from exc
        return qp.make_qp_allocator(name, effort_limit=effort_limit, solver=solver)
    if ":" not in name:
        raise AllocatorSpecError("controller.allocator", name,
                                 f"unknown allocator; use one of {BUILTIN_ALLOCATORS} or "
                                 "'package.module:ClassName'")
    module_name, _, class_name = name.partition(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:
        raise AllocatorSpecError("controller.allocator", name,
                                 f"module {module_name!r} does not import: {exc}") from exc
    cls = getattr(module, class_name, None)
    if cls is None:
        raise AllocatorSpecError("controller.allocator", name,
                                 f"module {module_name!r} has no attribute {class_name!r}")
    try:
        allocator = cls(effort_limit=effort_limit, solver=solver)
    except Exception as exc:
        raise AllocatorSpecError("controller.allocator", name,
                                 f"constructing {class_name}(effort_limit=..., solver=...) "
                                 f"failed: {exc}") from exc
    if not isinstance(allocator, Allocator):
        raise AllocatorSpecError("controller.allocator", name,
                                 "does not satisfy the Allocator protocol (needs reset(robot) "
                                 "and allocate(force, kin, q, v) -> AllocationResult)")
    return allocator

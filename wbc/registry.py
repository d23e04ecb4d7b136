"""Allocators by name: ``jt``, the QP allocators of :mod:`wbc.qp`, or a dotted path.

A scenario file selects the allocation step with ``controller.allocator``:

* ``"jt"`` -- the paper's tau = J^T F (clipped to ``plant.effort_limit`` if given);
* ``"qp_force"`` / ``"qp_dynamics"`` -- the QP allocators (solver ``controller.qp_solver``);
* ``"qp_wbc"`` -- the whole-body QP with contacts (:mod:`wbc.qp.wholebody`);
* ``"package.module:ClassName"`` -- any class whose instances satisfy
  :class:`wbc.allocation.Allocator`, constructed with keyword arguments
  ``effort_limit`` and ``solver``.
"""

from __future__ import annotations

import importlib

import numpy as np

from robots.errors import close_matches
from wbc.allocation import Allocator, JacobianTranspose
from wbc.errors import AllocatorSpecError

BUILTIN_ALLOCATORS = ("jt", "qp_force", "qp_dynamics", "qp_wbc")


def make_allocator(name: str, effort_limit: np.ndarray | None, solver: str = "proxsuite",
                   **options: object) -> Allocator:
    """Build the allocator called ``name`` (see module docstring); ``options`` go to a
    built-in QP allocator's constructor (e.g. ``gains=`` and ``trunk=`` of ``qp_wbc``)."""
    if name == "jt":
        return JacobianTranspose(effort_limit)
    if name in ("qp_force", "qp_dynamics", "qp_wbc"):
        try:
            from wbc import qp
        except ImportError as exc:  # pragma: no cover - depends on installation
            raise AllocatorSpecError("controller.allocator", name,
                                     f"needs the QP extras (pip install 'l1wbc[qp]'): {exc}"
                                     ) from exc
        return qp.make_qp_allocator(name, effort_limit=effort_limit, solver=solver, **options)
    if ":" not in name:
        raise AllocatorSpecError("controller.allocator", name,
                                 f"unknown allocator; use one of {BUILTIN_ALLOCATORS} or "
                                 "'package.module:ClassName'" + close_matches(
                                     name, BUILTIN_ALLOCATORS))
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

"""Allocators by name: ``jt``, the QP allocators of :mod:`wbc.qp`, or a dotted path.

A scenario file selects the allocation step with ``controller.allocator``:

* ``"jt"`` -- the paper's tau = J^T F (clipped to ``plant.effort_limit`` if given);
* ``"qp_force"`` / ``"qp_dynamics"`` -- the QP allocators (solver ``controller.qp_solver``);
* ``"qp_wbc"`` -- the whole-body QP with contacts and the legged layer (:mod:`wbc.wholebody`);
* ``"package.module:ClassName"`` or ``"path/to/file.py:ClassName"`` -- any class whose
  instances satisfy :class:`wbc.allocation.Allocator`, constructed with keyword arguments
  ``effort_limit`` and ``solver``. A relative file path in a scenario file is resolved
  against that file's folder (:func:`scenarios.files.read_scenario` does it). Loading a
  plug-in runs its code.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np

from robots.errors import close_matches
from wbc.allocation import Allocator, JacobianTranspose
from wbc.errors import AllocatorSpecError
from wbc.qp.factory import QP_ALLOCATORS, make_qp_allocator

WHOLE_BODY = "qp_wbc"
BUILTIN_ALLOCATORS = ("jt", *QP_ALLOCATORS, WHOLE_BODY)


def make_allocator(name: str, effort_limit: np.ndarray | None, solver: str = "proxsuite",
                   **options: object) -> Allocator:
    """Build the allocator called ``name`` (see module docstring); ``options`` go to a
    built-in QP allocator's constructor (e.g. ``gains=`` and ``trunk=`` of ``qp_wbc``)."""
    if name == "jt":
        return JacobianTranspose(effort_limit)
    if name in QP_ALLOCATORS:
        return make_qp_allocator(name, effort_limit=effort_limit, solver=solver, **options)
    if name == WHOLE_BODY:
        from wbc.wholebody import WholeBodyAllocator  # the legged layer loads on use

        return WholeBodyAllocator(effort_limit, solver, **options)  # type: ignore[arg-type]
    if ":" not in name:
        raise AllocatorSpecError("controller.allocator", name,
                                 f"unknown allocator; use one of {BUILTIN_ALLOCATORS} or "
                                 "'package.module:ClassName'" + close_matches(
                                     name, BUILTIN_ALLOCATORS))
    module_name, _, class_name = name.rpartition(":")
    module = _import_plugin(name, module_name)
    cls = getattr(module, class_name, None)
    if cls is None:
        raise AllocatorSpecError("controller.allocator", name,
                                 f"module {module_name!r} has no attribute {class_name!r}")
    try:
        allocator = cls(effort_limit=effort_limit, solver=solver)
    except (KeyboardInterrupt, GeneratorExit):
        raise
    except BaseException as exc:  # SystemExit too: a plug-in must not end the program
        raise AllocatorSpecError("controller.allocator", name,
                                 f"constructing {class_name}(effort_limit=..., solver=...) "
                                 f"failed: {exc}") from exc
    if not isinstance(allocator, Allocator):
        raise AllocatorSpecError("controller.allocator", name,
                                 "does not satisfy the Allocator protocol (needs reset(robot) "
                                 "and allocate(force, kin) -> AllocationResult)")
    return allocator


def _import_plugin(spec: str, module_name: str) -> ModuleType:
    """Import ``module_name``: a dotted module on sys.path, or a ``.py`` file path.

    Importing runs the module's code, like running a Python script (see the README's
    security section). Any exception it raises, ``SystemExit`` included, becomes one
    AllocatorSpecError naming the spec.
    """
    try:
        if module_name.endswith(".py"):
            path = Path(module_name)
            if not path.is_file():
                raise AllocatorSpecError("controller.allocator", spec,
                                         f"plug-in file {module_name!r} does not exist")
            unique = f"l1wbc_plugin_{abs(hash(str(path.resolve())))}"
            if unique in sys.modules:
                return sys.modules[unique]
            loader_spec = importlib.util.spec_from_file_location(unique, path)
            if loader_spec is None or loader_spec.loader is None:
                raise AllocatorSpecError("controller.allocator", spec,
                                         f"{module_name!r} is not an importable Python file")
            module = importlib.util.module_from_spec(loader_spec)
            sys.modules[unique] = module
            try:
                loader_spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[unique]
                raise
            return module
        return importlib.import_module(module_name)
    except AllocatorSpecError:
        raise
    except (KeyboardInterrupt, GeneratorExit):
        raise
    except BaseException as exc:  # noqa: BLE001 - SystemExit from a plug-in included
        what = "exited" if isinstance(exc, SystemExit) else "does not import"
        raise AllocatorSpecError("controller.allocator", spec,
                                 f"module {module_name!r} {what}: {type(exc).__name__}: "
                                 f"{exc}") from None

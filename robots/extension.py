"""The compiled extension ``_l1wbc_tick`` and whether runs use it.

One module, built at install by scikit-build-core (``CMakeLists.txt``) where a C++
compiler is present, holds the package's compiled code: the whole-body tick's seam
(:mod:`wbc.wholebody.native`), the Pinocchio pass (:mod:`robots.compiled_pass`) and the
contact plant's step (:mod:`robots.compiled_contact`). It is
active when it was built, its ProxSuite headers are the installed ProxSuite's version (the
seam then runs the same solver code as the Python backend), and ``L1WBC_TICK`` is not
``python``. :func:`active_path` names the path and, for the Python one, why; ``l1wbc
--version`` prints it.
"""

from __future__ import annotations

import functools
import os
from types import ModuleType

PATH_VARIABLE = "L1WBC_TICK"
"""Environment variable: ``python`` runs the reference path even where the extension is
built (``compiled``, or unset, takes the extension when it can)."""


@functools.cache
def _load() -> tuple[ModuleType | None, str]:
    """(the extension, "") or (None, why the Python path runs)."""
    choice = os.environ.get(PATH_VARIABLE, "").strip().lower()
    if choice == "python":
        return None, f"{PATH_VARIABLE}=python"
    if choice not in ("", "compiled"):
        return None, f"{PATH_VARIABLE}={choice!r} is neither 'python' nor 'compiled'"
    try:
        import _l1wbc_tick as module
    except ImportError as exc:
        return None, f"the extension _l1wbc_tick is not built ({exc})"
    import proxsuite

    if proxsuite.__version__ != module.PROXSUITE_VERSION:
        return None, (f"_l1wbc_tick was built against ProxSuite {module.PROXSUITE_VERSION}, "
                      f"ProxSuite {proxsuite.__version__} is installed")
    return module, ""


def extension() -> ModuleType | None:
    """The compiled module when the compiled path is active, else None."""
    return _load()[0]


def has_dynamics_pass() -> bool:
    """Whether the active extension carries the compiled Pinocchio pass (it is built where
    Pinocchio's headers were found at install)."""
    module = extension()
    return module is not None and hasattr(module, "DynamicsPass")


def active_path() -> str:
    """``compiled (...)`` or ``python (why)``: the path ``qp_wbc``'s built-in tick takes."""
    module, why = _load()
    if module is None:
        return f"python ({why})"
    dynamics = ("Pinocchio pass and contact step" if hasattr(module, "DynamicsPass")
                else "no Pinocchio pass")
    return (f"compiled (_l1wbc_tick: ProxSuite {module.PROXSUITE_VERSION}, "
            f"Eigen {module.EIGEN_VERSION}, {dynamics})")

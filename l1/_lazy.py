"""Import python-control on first use, not at import time.

``import control`` pulls in scipy.signal, scipy.stats and matplotlib: about 2 s of a CLI
start that only needs them to design an L1 filter or run the design checks. The L1 modules
bind ``control`` to a lazily loaded module instead (:class:`importlib.util.LazyLoader`):
the real import happens at the first attribute access.
"""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType


def lazy_module(name: str) -> ModuleType:
    """``name`` as a module that is executed on first attribute access."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None:
        raise ModuleNotFoundError(f"No module named {name!r}")
    loader = importlib.util.LazyLoader(spec.loader)
    spec.loader = loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    loader.exec_module(module)
    return module


control = lazy_module("control")

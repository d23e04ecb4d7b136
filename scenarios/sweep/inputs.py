"""The files a sweep's cases load besides the sweep's TOML, and the hash of their bytes.

A sweep's digest (``sweep.json``, and the schema metadata of every Parquet part) covers
the sweep table and the expanded cases, and also the bytes of every file a case reads
when it runs: the robot's URDF (which lists its meshes) and SRDF, and each plug-in
allocator's Python file. ``--resume`` then refuses a folder whose rows were computed
from other bytes, naming the file that changed, as it refuses a changed TOML.
"""

from __future__ import annotations

import hashlib
import importlib.util
from collections.abc import Iterable
from pathlib import Path

from robots.urdf import resolve
from scenarios.config import Scenario
from scenarios.models import robot_spec


def case_files(scenario: Scenario) -> set[Path]:
    """Absolute paths of the files ``scenario`` loads: URDF, SRDF, plug-in modules."""
    files: set[Path] = set()
    if scenario.robot.kind == "urdf":
        spec = robot_spec(scenario)
        for key, name in (("robot.urdf", spec.urdf), ("robot.srdf", spec.srdf)):
            if name:
                files.add(resolve(name, key).resolve())
    allocators = [scenario.controller.allocator,
                  *(c.partition("@")[2] for c in scenario.controllers if "@" in c)]
    for allocator in allocators:
        module = allocator.rpartition(":")[0]
        path = _module_file(module) if module else None
        if path is not None:
            files.add(path)
    return files


def _module_file(module: str) -> Path | None:
    """The source file of a plug-in module (a ``.py`` path or a dotted name), if any."""
    if module.endswith(".py"):
        path = Path(module)
        return path.resolve() if path.is_file() else None
    try:
        found = importlib.util.find_spec(module)
    except (ImportError, ValueError):  # checked, with its message, when the case is built
        return None
    origin = getattr(found, "origin", None)
    return Path(origin).resolve() if origin and Path(origin).is_file() else None


def input_hashes(scenarios: Iterable[Scenario]) -> dict[str, str]:
    """``{absolute path: sha256 of its bytes}`` of every file the scenarios load."""
    paths = set().union(*(case_files(s) for s in scenarios))
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(paths)}


def changed_inputs(before: dict[str, str], now: dict[str, str]) -> list[str]:
    """The paths whose bytes differ between two :func:`input_hashes` (or that one lacks)."""
    return sorted(p for p in before.keys() | now.keys() if before.get(p) != now.get(p))

"""Finding and reading scenario files: built-in names, TOML, ``--set`` overrides, plug-in
paths relative to the file, and :func:`read_scenario`, which also type-checks
(:mod:`scenarios.schema`) and validates (:mod:`scenarios.validation`) what it read.
The dataclasses a file fills are in :mod:`scenarios.config`.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from robots.errors import close_matches
from scenarios.config import Scenario
from scenarios.schema import ScenarioError, from_dict
from scenarios.validation import validate

MAX_FILE_BYTES = 1 << 20
"""A scenario file larger than this is refused before it is parsed."""


def builtin_names() -> list[str]:
    """Names of the scenarios shipped in ``scenarios/data``."""
    root = resources.files("scenarios") / "data"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def read_raw(name_or_file: str) -> tuple[dict, str]:
    """The TOML table of a built-in name or a file path, and where it came from."""
    path = Path(name_or_file)
    try:
        if name_or_file in builtin_names():
            source = resources.files("scenarios") / "data" / f"{name_or_file}.toml"
            text = source.read_text(encoding="utf-8")
        elif path.is_file():
            if path.stat().st_size > MAX_FILE_BYTES:
                raise ScenarioError("scenario", name_or_file, f"is larger than "
                                    f"{MAX_FILE_BYTES // 1024} KiB: not a scenario file")
            source, text = path, path.read_text(encoding="utf-8")
        else:
            names = builtin_names()
            raise ScenarioError("scenario", name_or_file, "is neither a file nor a built-in "
                                f"scenario (built-in: {', '.join(names)})"
                                + close_matches(name_or_file, names))
    except UnicodeDecodeError as exc:
        raise ScenarioError("scenario", name_or_file, f"is not UTF-8 text ({exc.reason} at "
                            f"byte {exc.start})") from None
    except OSError as exc:
        raise ScenarioError("scenario", name_or_file, f"cannot be read: {exc.strerror}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("scenario", str(source), f"is not valid TOML: {exc}") from None
    if "name" not in raw and isinstance(source, Path):  # the output folder is named after it
        raw["name"] = source.stem
    return raw, str(source)


def parse_override(assignment: str) -> tuple[str, Any]:
    """``"a.b=VALUE"`` -> (``"a.b"``, VALUE parsed as TOML; bare words are strings)."""
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError("--set", assignment, "must look like dotted.key=value")
    try:
        return key, tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        if text.strip().replace("_", "").replace("-", "").replace(".", "").replace(
                ":", "").isalnum():
            return key, text.strip()
        raise ScenarioError(f"--set {key}", text, "is not a TOML value") from None


def apply_override(raw: dict, key: str, value: Any) -> None:
    """Set ``raw[a][b]... = value`` for dotted ``key``, creating tables as needed."""
    parts = key.split(".")
    node = raw
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ScenarioError(".".join(parts[: i + 1]), child, "is not a table")
        node = child
    node[parts[-1]] = value


def read_scenario(name_or_file: str, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Read, override, type-check and validate a scenario without building its robot.

    :func:`scenarios.build.load_scenario` adds the checks that need the robot model
    (shapes per task axis and actuator, reach, effort limits): use that one.
    """
    raw, source = read_raw(name_or_file)
    if Path(source).is_file():
        resolve_plugin_paths(raw, Path(source).resolve().parent)
    for assignment in overrides:
        apply_override(raw, *parse_override(assignment))
    scenario = from_dict(Scenario, raw)
    validate(scenario)
    return scenario


def _resolved(spec: str, folder: Path) -> str:
    """``file.py:Class`` with a relative file made absolute against ``folder``."""
    module, sep, cls = spec.rpartition(":")
    if not sep or not module.endswith(".py") or Path(module).is_absolute():
        return spec
    return f"{folder / module}:{cls}"


def resolve_plugin_paths(raw: dict, folder: Path) -> None:
    """Make relative ``file.py:Class`` plug-in paths of a scenario file absolute against
    the file's folder (``controller.allocator`` and ``NAME@ALLOCATOR`` run specs)."""
    controller = raw.get("controller")
    if isinstance(controller, dict) and isinstance(controller.get("allocator"), str):
        controller["allocator"] = _resolved(controller["allocator"], folder)
    specs = raw.get("controllers")
    if isinstance(specs, list):
        for i, spec in enumerate(specs):
            if isinstance(spec, str) and "@" in spec:
                name, _, allocator = spec.partition("@")
                specs[i] = f"{name}@{_resolved(allocator, folder)}"

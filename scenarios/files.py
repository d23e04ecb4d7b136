"""Finding and reading scenario files: built-in names, TOML, ``--set`` overrides, plug-in
paths relative to the file, and :func:`read_scenario`, which also type-checks
(:mod:`scenarios.schema`) and validates (:mod:`scenarios.validation`) what it read.
The dataclasses a file fills are in :mod:`scenarios.config`.
"""

from __future__ import annotations

import sys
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
    except (ValueError, RecursionError) as exc:  # also a 5000-digit integer, deep arrays
        raise ScenarioError("scenario", str(source), f"is not valid TOML: "
                            f"{toml_reason(exc)}") from None
    check_nesting(raw, "scenario", str(source))
    if "name" not in raw and isinstance(source, Path):  # the output folder is named after it
        raw["name"] = source.stem
    return raw, str(source)


def parse_override(assignment: str) -> tuple[str, Any]:
    """``"a.b=VALUE"`` -> (``"a.b"``, VALUE parsed as TOML; bare words are strings)."""
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError("--set", _shown(assignment), "must look like dotted.key=value")
    parts = key.split(".")
    if len(parts) > MAX_KEY_DEPTH or len(key) > MAX_KEY_LENGTH or not all(parts):
        raise ScenarioError("--set", _shown(key), "is not a scenario key: at most "
                            f"{MAX_KEY_DEPTH} non-empty names joined by '.', at most "
                            f"{MAX_KEY_LENGTH} characters (e.g. controller.l1.k)")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
        check_nesting(value, f"--set {key}", _shown(text))
        return key, value
    except (ValueError, RecursionError) as exc:
        if isinstance(exc, ScenarioError):
            raise
        if not isinstance(exc, tomllib.TOMLDecodeError):  # too many digits, too deep
            raise ScenarioError(f"--set {key}", _shown(text), f"is not a TOML value: "
                                f"{toml_reason(exc)}") from None
        if text.strip().replace("_", "").replace("-", "").replace(".", "").replace(
                ":", "").isalnum():
            return key, text.strip()
        raise ScenarioError(f"--set {key}", text, "is not a TOML value") from None


MAX_NESTING = 16
"""Tables and arrays nest at most this deep in a scenario file or ``--set`` value (the
schema's deepest key, a matrix in ``controller.l1``, has depth 4)."""


def toml_reason(exc: BaseException) -> str:
    """What :func:`tomllib.loads` found wrong, in a user's words."""
    if isinstance(exc, RecursionError):
        return f"arrays or tables nest deeper than {MAX_NESTING} levels"
    if not isinstance(exc, tomllib.TOMLDecodeError) and "digits" in str(exc):
        return (f"an integer has more than {sys.get_int_max_str_digits()} digits (no "
                "scenario value needs that many)")
    return str(exc)


def check_nesting(value: Any, key: str, shown: str) -> None:
    """ScenarioError on ``key`` when tables or arrays in ``value`` nest deeper than
    :data:`MAX_NESTING` (walked without recursion: a 5000-level value is fine to check)."""
    stack = [(value, 0)]
    while stack:
        node, level = stack.pop()
        if level > MAX_NESTING:
            raise ScenarioError(key, shown, f"nests tables or arrays deeper than "
                                f"{MAX_NESTING} levels: not a scenario")
        children = node.values() if isinstance(node, dict) else node \
            if isinstance(node, list) else ()
        stack.extend((child, level + 1) for child in children
                     if isinstance(child, dict | list))


MAX_KEY_DEPTH = 8
"""A dotted ``--set`` key has at most this many parts (the schema's deepest has 3)."""
MAX_KEY_LENGTH = 200
"""A dotted ``--set`` key has at most this many characters."""
MAX_SHOWN = 80
"""A value quoted in a message is cut to this many characters."""


def _shown(text: str) -> str:
    """``text``, cut to :data:`MAX_SHOWN` characters (``...`` marks the cut)."""
    return text if len(text) <= MAX_SHOWN else f"{text[:MAX_SHOWN - 3]}..."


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
        resolve_relative_paths(raw, Path(source).resolve().parent)
    for assignment in overrides:
        apply_override(raw, *parse_override(assignment))
    scenario = from_dict(Scenario, raw)
    validate(scenario)
    return scenario


def _robot_file(path: str, folder: Path, written: bool) -> str:
    """``path`` unchanged when example-robot-data has it, no file lies at ``folder /
    path``, or (unless ``written``) the working directory reaches that same file by it;
    else that file, absolute."""
    from robots.urdf import example_robot_data_dir

    data = example_robot_data_dir()
    if data is not None and (data / path).is_file():
        return path
    local = folder / path
    if not local.is_file():
        return path
    if not written and (Path.cwd() / path).resolve() == local.resolve():
        return path
    return str(local.resolve())


def _resolved(spec: str, folder: Path) -> str:
    """``file.py:Class`` with a relative file made absolute against ``folder``."""
    module, sep, cls = spec.rpartition(":")
    if not sep or not module.endswith(".py") or Path(module).is_absolute():
        return spec
    return f"{folder / module}:{cls}"


def resolve_relative_paths(raw: dict, folder: Path, written: bool = False) -> None:
    """Make the relative paths of a scenario file absolute against the file's folder:
    ``file.py:Class`` plug-ins (``controller.allocator``, ``NAME@ALLOCATOR`` run specs),
    and ``robot.urdf`` / ``robot.srdf`` where the file lies there and example-robot-data
    does not have it (which is looked up first, as for any robot file). A robot file that
    the working directory reaches by the same relative path keeps the path as written
    (messages then quote it), unless the scenario is being ``written`` out (a copy that
    must rerun from anywhere)."""
    robot = raw.get("robot")
    if isinstance(robot, dict):
        for key in ("urdf", "srdf"):
            path = robot.get(key)
            if isinstance(path, str) and path and not Path(path).is_absolute():
                robot[key] = _robot_file(path, folder, written)
    controller = raw.get("controller")
    if isinstance(controller, dict) and isinstance(controller.get("allocator"), str):
        controller["allocator"] = _resolved(controller["allocator"], folder)
    specs = raw.get("controllers")
    if isinstance(specs, list):
        for i, spec in enumerate(specs):
            if isinstance(spec, str) and "@" in spec:
                name, _, allocator = spec.partition("@")
                specs[i] = f"{name}@{_resolved(allocator, folder)}"

"""Sweep files: a base scenario, controllers and axes, expanded into validated cases.

A sweep is a TOML file (built-in ones live in ``scenarios/sweeps``)::

    name = "paper-robustness"
    description = "object mass x 1 Hz disturbance amplitude, PD vs L1+PD"
    base = "paper-fig4"              # built-in scenario or path (relative to this file)
    controllers = ["pd", "l1pd"]
    timeout_s = 300.0                # per case and controller, wall clock [s]

    [set]                            # fixed overrides of the base, dotted keys
    "disturbance.frequency" = 1.0

    [[axis]]                         # grid values
    key = "plant.object_mass"
    values = [2.5, 5.0, 10.0, 20.0]

    [[axis]]                         # range: start/stop/num, scale "linear" or "log"
    key = "disturbance.amplitude"
    start = 0.0
    stop = 30.0
    num = 7

    [[axis]]                         # sampled in [low, high] (see [sampling])
    key = "controller.model_mass_error"
    low = -0.3
    high = 0.3

    [sampling]                       # needed when an axis is sampled
    method = "lhs"                   # "lhs" (Latin hypercube) or "random"
    n = 16
    seed = 0

Cases are the Cartesian product of the grid/range axes (in file order) crossed with the
``n`` sample points of the sampled axes (drawn jointly). Every case is type-checked and
validated as a full scenario before anything runs, as ``l1wbc run`` checks one: ranges,
effort limits against the gravity load, the L1 design, and every controller's allocator
and QP solver (each distinct one constructed once). A case's id is a hash of its
parameters, so ids and parameters depend only on the file (and its seed).

Every count and size is bounded (:mod:`scenarios.sweep.limits`: at most 100 000 cases and
1 000 000 rows, integers that fit 64 bits, a finite ``timeout_s`` of at most 7 days, ...),
and the number of cases is checked before any is built.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from l1.errors import L1DesignError
from scenarios.config import Scenario
from scenarios.files import apply_override, builtin_names, check_nesting, read_raw, toml_reason
from scenarios.schema import ScenarioError, from_dict
from scenarios.sweep.axes import (
    NOT_SWEEPABLE,
    Axis,
    known_keys,
    parse_axis,
    parse_sampling,
    sample_points,
    schema_leaf,
    typed,
)
from scenarios.sweep.inputs import input_hashes
from scenarios.sweep.limits import (
    MAX_AXES,
    MAX_CASES,
    MAX_CONTROLLERS,
    MAX_FILE_BYTES,
    MAX_NAME,
    MAX_OVERRIDES,
    MAX_ROWS,
    MAX_STRING,
    check_count,
    check_timeout,
    check_value,
)
from scenarios.validation import NAME_PATTERN, check_controller_spec, validate
from wbc.errors import AllocatorSpecError

TOP_KEYS = ("name", "description", "base", "controllers", "timeout_s", "set", "axis",
            "sampling")
DEFAULT_TIMEOUT_S = 300.0


@dataclass(frozen=True)
class Case:
    """One point of the sweep: ``params`` maps axis key -> value; ``scenario`` is complete."""

    case_id: str
    params: dict[str, Any]
    scenario: Scenario


@dataclass(frozen=True)
class Sweep:
    """A parsed, validated sweep.

    Attributes:
        name, description: from the file. source: where it was read from.
        base: the base scenario's name or path. overrides: fixed (key, value) pairs.
        controllers: run for every case. axes: the swept keys.
        sampling: (method, n, seed) or ``None`` when no axis is sampled.
        timeout_s: wall-clock limit of one case x controller [s].
        cases: the expanded cases. digest: hash of everything that defines the results,
        the loaded files' bytes included. inputs: ``{path: sha256}`` of those files.
    """

    name: str
    description: str
    source: str
    base: str
    overrides: tuple[tuple[str, Any], ...]
    controllers: tuple[str, ...]
    axes: tuple[Axis, ...]
    sampling: tuple[str, int, int] | None
    timeout_s: float
    cases: tuple[Case, ...]
    digest: str
    inputs: dict[str, str]

    def manifest(self) -> dict:
        """JSON-friendly description (``sweep.json`` in the output folder)."""
        return {"name": self.name, "description": self.description, "source": self.source,
                "base": self.base, "digest": self.digest, "inputs": self.inputs,
                "controllers": list(self.controllers),
                "axes": [{"key": a.key, "kind": a.kind.__name__, "scale": a.scale,
                          "values": _jsonable(list(a.values)) if a.values else None,
                          "low": a.low, "high": a.high} for a in self.axes],
                "sampling": list(self.sampling) if self.sampling else None,
                "timeout_s": self.timeout_s, "n_cases": len(self.cases)}

# --- finding and reading ---------------------------------------------------------------


def builtin_sweeps() -> list[str]:
    """Names of the sweeps shipped in ``scenarios/sweeps``."""
    root = resources.files("scenarios") / "sweeps"
    if not root.is_dir():  # an install without the package data
        return []
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_sweep(name_or_file: str) -> Sweep:
    """Read, validate and expand a sweep (built-in name or path); raises ScenarioError."""
    path = Path(name_or_file)
    if name_or_file in builtin_sweeps():
        text = (resources.files("scenarios") / "sweeps" / f"{name_or_file}.toml").read_text()
        source, folder = f"builtin:{name_or_file}", None
    elif path.is_file():
        text, source, folder = _read_text(path), str(path), path.resolve().parent
    else:
        raise ScenarioError("sweep", name_or_file, "is neither a file nor a built-in sweep "
                            f"(built-in: {', '.join(builtin_sweeps())})")
    try:
        raw = tomllib.loads(text)
    except (ValueError, RecursionError) as exc:  # also a 5000-digit integer, deep arrays
        raise ScenarioError("sweep", source, f"is not valid TOML: {toml_reason(exc)}"
                            ) from None
    check_nesting(raw, "sweep", source)
    return parse_sweep(raw, source, folder)


def parse_sweep(raw: dict, source: str = "<dict>", folder: Path | None = None) -> Sweep:
    """Validate a sweep table and expand its cases (see the module docstring)."""
    known_keys(raw, TOP_KEYS, "")
    base = typed(raw, "base", str, None)
    if base is None:
        raise ScenarioError("base", None, "is required (a built-in scenario or a file)")
    if base not in builtin_names() and folder is not None and (folder / base).is_file():
        base = str(folder / base)
    base_raw, _ = read_raw(base)
    overrides = tuple(_flatten(typed(raw, "set", dict, {}), "set"))
    check_count("set", len(overrides), MAX_OVERRIDES, "overrides")
    for key, value in overrides:
        if key in NOT_SWEEPABLE:  # the sweep's own top-level key would silently win
            raise ScenarioError(f"set.{key}", value, "is the sweep's own top-level key: "
                                f"write {key} = ... above [set]")
        schema_leaf(key, f"set.{key}", value)
        check_value(f"set.{key}", value)
        apply_override(base_raw, key, value)
    controllers = tuple(typed(raw, "controllers", list, None) or ("pd", "l1pd"))
    check_count("controllers", len(controllers), MAX_CONTROLLERS, "controllers")
    for i, spec in enumerate(controllers):
        if not isinstance(spec, str):
            raise ScenarioError(f"controllers[{i}]", spec, "must be a string (NAME[@ALLOCATOR])")
        check_controller_spec(f"controllers[{i}]", spec)  # NAME or NAME@ALLOCATOR
    timeout = typed(raw, "timeout_s", (int, float), DEFAULT_TIMEOUT_S)
    check_timeout(timeout)
    raw_axes = typed(raw, "axis", list, [])
    check_count("axis", len(raw_axes), MAX_AXES, "axes")
    axes = tuple(parse_axis(a, i) for i, a in enumerate(raw_axes))
    keys = [a.key for a in axes]
    for i, key in enumerate(keys):
        if key in keys[:i]:
            raise ScenarioError(f"axis[{i}].key", key, "is swept twice")
    sampling = parse_sampling(raw.get("sampling"), any(a.values is None for a in axes))
    n_cases = math.prod(len(a.values) for a in axes if a.values is not None) * (
        sampling[1] if sampling and any(a.values is None for a in axes) else 1)
    check_count("axis", n_cases, MAX_CASES, "cases (the product of the axis lengths and "
                "sampling.n)")
    check_count("controllers", n_cases * len(controllers), MAX_ROWS,
                "rows (cases x controllers)")
    name = typed(raw, "name", str, Path(source).stem.removeprefix("builtin:"))
    if len(name) > MAX_NAME:
        raise ScenarioError("name", name[:40] + "...", f"is longer than {MAX_NAME} characters")
    if "name" not in raw:  # from the file's stem: made safe, not refused
        name = "".join(c if c.isalnum() or c in "._-" else "_" for c in name).strip("._") \
            or "sweep"
    if not NAME_PATTERN.fullmatch(name):
        raise ScenarioError("name", name, "must be a plain file name (letters, digits, '.', "
                            "'_', '-'; no path, no leading dot): it names the sweep's folder")
    description = typed(raw, "description", str, "")
    if len(description) > MAX_STRING:
        raise ScenarioError("description", description[:40] + "...",
                            f"is longer than {MAX_STRING} characters")
    cases = expand(axes, sampling, base_raw, controllers)
    inputs = input_hashes(c.scenario for c in cases)
    digest = _digest({"base": base_raw, "controllers": controllers, "timeout_s": timeout,
                      "cases": [[c.case_id, c.params] for c in cases], "inputs": inputs})
    return Sweep(name=name, description=description, source=source,
                 base=base, overrides=overrides, controllers=controllers, axes=axes,
                 sampling=sampling, timeout_s=float(timeout), cases=cases, digest=digest,
                 inputs=inputs)

def expand(axes: tuple[Axis, ...], sampling: tuple[str, int, int] | None, base_raw: dict,
           controllers: tuple[str, ...]) -> tuple[Case, ...]:
    """All cases, each validated as a complete scenario that every controller can run."""
    grid_axes = [a for a in axes if a.values is not None]
    points = sample_points(axes, *sampling) if sampling else [{}]
    cases, seen = [], set()
    built: set[tuple] = set()  # allocators already built once (see build.check_runnable)
    for combo in itertools.product(*(a.values for a in grid_axes)):
        for point in points:
            given = dict(zip((a.key for a in grid_axes), combo, strict=True)) | point
            params = {a.key: given[a.key] for a in axes}
            case_id = _digest(params)[:12]
            if case_id in seen:  # e.g. two LHS points rounded to the same integer
                continue
            seen.add(case_id)
            cases.append(Case(case_id, params, _scenario(base_raw, params, controllers,
                                                         built)))
    return tuple(cases)


def _scenario(base_raw: dict, params: dict[str, Any], controllers: tuple[str, ...],
              built: set[tuple] | None = None) -> Scenario:
    """The case's scenario, checked as thoroughly as ``l1wbc run`` checks one before it runs.

    Bad input must be one message before the first case runs, not an ``error`` row per
    case, so beyond the schema this runs what a worker would only find out at run time.
    """
    raw = json.loads(json.dumps(base_raw))
    for key, value in params.items():
        apply_override(raw, key, value)
    raw["controllers"] = list(controllers)
    try:
        scenario = from_dict(Scenario, raw)
        validate(scenario)
        from scenarios import build  # needs Pinocchio; build imports scenarios.config

        build.check_runnable(scenario, controllers, set() if built is None else built)
    except (ScenarioError, AllocatorSpecError, L1DesignError) as exc:
        key, value, reason = _parts(exc)
        raise ScenarioError(key, value, f"{reason} (in the sweep case "
                            f"{_jsonable(params)})") from None
    return scenario


def _parts(exc: ScenarioError | AllocatorSpecError | L1DesignError) -> tuple[str, Any, str]:
    if isinstance(exc, ScenarioError):
        return exc.key, exc.value, exc.reason
    if isinstance(exc, L1DesignError):  # field names an L1 design parameter
        return f"controller.l1 ({exc.field})", exc.value, exc.reason
    return exc.field, exc.value, exc.reason

# --- small helpers ---------------------------------------------------------------------


def _read_text(path: Path) -> str:
    """A sweep file's text: at most ``MAX_FILE_BYTES`` of UTF-8, else a ScenarioError."""
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError("sweep", str(path), f"is {size:,} bytes; a sweep file is at "
                                f"most {MAX_FILE_BYTES:,} bytes")
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError("sweep", str(path), f"is not UTF-8 text ({exc.reason} at byte "
                            f"{exc.start})") from None
    except OSError as exc:
        raise ScenarioError("sweep", str(path), f"cannot be read ({exc.strerror})") from None


def _flatten(table: dict, where: str, prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for key, value in table.items():
        dotted = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            out.extend(_flatten(value, where, dotted))
        else:
            out.append((dotted, value))
    return out


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value))


def _digest(value: Any) -> str:
    return hashlib.sha1(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()

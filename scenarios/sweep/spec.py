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
validated as a full scenario before anything runs. A case's id is a hash of its
parameters, so ids and parameters depend only on the file (and its seed).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import itertools
import json
import math
import tomllib
import typing
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import qmc

from scenarios.config import (CONTROLLERS, Scenario, apply_override, builtin_names, read_raw,
                              validate)
from scenarios.schema import ScenarioError, from_dict

TOP_KEYS = ("name", "description", "base", "controllers", "timeout_s", "set", "axis",
            "sampling")
AXIS_KEYS = ("key", "values", "start", "stop", "num", "scale", "low", "high")
SAMPLING_KEYS = ("method", "n", "seed")
NOT_SWEEPABLE = ("name", "description", "controllers")
DEFAULT_TIMEOUT_S = 300.0


@dataclass(frozen=True)
class Axis:
    """One swept scenario key.

    Attributes:
        key: dotted scenario key, e.g. ``"plant.object_mass"``.
        values: the grid values (in the key's type), or ``None`` for a sampled axis.
        low, high: bounds of a sampled axis (in the key's unit), else ``None``.
        scale: ``"linear"`` or ``"log"`` (ranges and samples).
        kind: the key's scalar type (float, int, str, bool) or ``list`` for list keys.
    """

    key: str
    values: tuple | None
    low: float | None = None
    high: float | None = None
    scale: str = "linear"
    kind: type = float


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
        cases: the expanded cases. digest: hash of everything that defines the results.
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

    def manifest(self) -> dict:
        """JSON-friendly description (``sweep.json`` in the output folder)."""
        return {"name": self.name, "description": self.description, "source": self.source,
                "base": self.base, "digest": self.digest,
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
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_sweep(name_or_file: str) -> Sweep:
    """Read, validate and expand a sweep (built-in name or path); raises ScenarioError."""
    path = Path(name_or_file)
    if name_or_file in builtin_sweeps():
        text = (resources.files("scenarios") / "sweeps" / f"{name_or_file}.toml").read_text()
        source, folder = f"builtin:{name_or_file}", None
    elif path.is_file():
        text, source, folder = path.read_text(), str(path), path.resolve().parent
    else:
        raise ScenarioError("sweep", name_or_file, "is neither a file nor a built-in sweep "
                            f"(built-in: {', '.join(builtin_sweeps())})")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("sweep", source, f"is not valid TOML: {exc}") from exc
    return parse_sweep(raw, source, folder)


def parse_sweep(raw: dict, source: str = "<dict>", folder: Path | None = None) -> Sweep:
    """Validate a sweep table and expand its cases (see the module docstring)."""
    _known(raw, TOP_KEYS, "")
    base = _typed(raw, "base", str, None)
    if base is None:
        raise ScenarioError("base", None, "is required (a built-in scenario or a file)")
    if base not in builtin_names() and folder is not None and (folder / base).is_file():
        base = str(folder / base)
    base_raw, _ = read_raw(base)
    overrides = tuple(_flatten(_typed(raw, "set", dict, {}), "set"))
    for key, value in overrides:
        schema_leaf(key, f"set.{key}", value)
        apply_override(base_raw, key, value)
    controllers = tuple(_typed(raw, "controllers", list, None) or ("pd", "l1pd"))
    for i, name in enumerate(controllers):
        if name not in CONTROLLERS:
            raise ScenarioError(f"controllers[{i}]", name, f"must be one of {CONTROLLERS}")
    timeout = _typed(raw, "timeout_s", (int, float), DEFAULT_TIMEOUT_S)
    if not timeout > 0:
        raise ScenarioError("timeout_s", timeout, "must be positive")
    axes = tuple(_axis(a, i) for i, a in enumerate(_typed(raw, "axis", list, [])))
    keys = [a.key for a in axes]
    for i, key in enumerate(keys):
        if key in keys[:i]:
            raise ScenarioError(f"axis[{i}].key", key, "is swept twice")
    sampling = _sampling(raw.get("sampling"), any(a.values is None for a in axes))
    cases = expand(axes, sampling, base_raw, controllers)
    name = _typed(raw, "name", str, Path(source).stem.removeprefix("builtin:"))
    digest = _digest({"base": base_raw, "controllers": controllers, "timeout_s": timeout,
                      "cases": [[c.case_id, c.params] for c in cases]})
    return Sweep(name=name, description=_typed(raw, "description", str, ""), source=source,
                 base=base, overrides=overrides, controllers=controllers, axes=axes,
                 sampling=sampling, timeout_s=float(timeout), cases=cases, digest=digest)


# --- the schema ------------------------------------------------------------------------


def schema_leaf(key: str, where: str, value: Any = None) -> type:
    """The scalar type (float, int, str, bool; ``list`` for list keys) of a scenario key."""
    node: Any = Scenario
    parts = key.split(".")
    for i, part in enumerate(parts):
        if not dataclasses.is_dataclass(node):
            raise ScenarioError(where, key, f"{'.'.join(parts[:i])} is a value, not a table")
        hints = typing.get_type_hints(node)
        if part not in hints:
            close = difflib.get_close_matches(part, list(hints), n=1)
            hint = f"; did you mean {'.'.join([*parts[:i], close[0]])!r}?" if close else ""
            table = ".".join(parts[:i]) or "the scenario"
            raise ScenarioError(where, key, f"is not a scenario key ({table} has: "
                                f"{', '.join(sorted(hints))}){hint}")
        node = hints[part]
    if dataclasses.is_dataclass(node):
        raise ScenarioError(where, key, "is a table, not a value")
    args = [a for a in typing.get_args(node) if a is not type(None)] or [node]
    kind = typing.get_origin(args[0]) or args[0]
    return list if kind is list else kind


def coerce(kind: type, value: Any, where: str) -> Any:
    """``value`` as the axis's type (ints accepted for floats), or a ScenarioError."""
    if kind is float and isinstance(value, int | float) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise ScenarioError(where, value, "must be a finite number")
        return float(value)
    if kind is int and isinstance(value, float) and value.is_integer():
        return int(value)
    if kind in (int, str, bool, list) and isinstance(value, kind) and not (
            kind is int and isinstance(value, bool)):
        return value
    name = {float: "a number", int: "an integer", str: "a string", bool: "true or false",
            list: "a list"}[kind]
    raise ScenarioError(where, value, f"must be {name} (the key's type)")


# --- axes and sampling -----------------------------------------------------------------


def _axis(raw: Any, i: int) -> Axis:
    where = f"axis[{i}]"
    if not isinstance(raw, dict):
        raise ScenarioError(where, raw, "must be a table ([[axis]] with key = ...)")
    _known(raw, AXIS_KEYS, where)
    key = _typed(raw, "key", str, None, where)
    if key is None:
        raise ScenarioError(f"{where}.key", None, "is required")
    if key in NOT_SWEEPABLE:
        raise ScenarioError(f"{where}.key", key, "cannot be swept (list controllers in the "
                            "sweep's controllers)")
    kind = schema_leaf(key, f"{where}.key")
    scale = _typed(raw, "scale", str, "linear", where)
    if scale not in ("linear", "log"):
        raise ScenarioError(f"{where}.scale", scale, "must be 'linear' or 'log'")
    forms = [name for name, fields in (("values", ("values",)), ("range", ("start", "stop",
             "num")), ("sampled", ("low", "high"))) if any(f in raw for f in fields)]
    if len(forms) != 1:
        raise ScenarioError(where, key, "needs exactly one of values = [...], start/stop/num "
                            f"or low/high (got {forms or 'none'})")
    if forms[0] == "values":
        values = _typed(raw, "values", list, None, where)
        if not values:
            raise ScenarioError(f"{where}.values", values, f"is empty (axis {key})")
        out = tuple(coerce(kind, v, f"{where}.values[{j}] ({key})") for j, v in
                    enumerate(values))
        return Axis(key, _unique(out, f"{where}.values", key), scale=scale, kind=kind)
    if kind not in (float, int):
        raise ScenarioError(f"{where}.key", key, f"is of type {kind.__name__}; ranges and "
                            "samples need a numeric key (list its values instead)")
    if forms[0] == "range":
        start, stop = (_number(raw, f, where) for f in ("start", "stop"))
        num = _typed(raw, "num", int, None, where)
        if num is None or num < 1:
            raise ScenarioError(f"{where}.num", num, f"is an empty range (axis {key}): "
                                "num must be at least 1")
        grid = _spaced(start, stop, num, scale, where, key)
        if kind is int:
            if np.any(np.abs(grid - np.round(grid)) > 1e-9):
                raise ScenarioError(where, key, f"is an integer key but start/stop/num give "
                                    f"non-integer values {list(np.round(grid, 4))}")
            values = tuple(int(round(v)) for v in grid)
        else:
            values = tuple(float(v) for v in grid)
        return Axis(key, _unique(values, where, key), scale=scale, kind=kind)
    low, high = (_number(raw, f, where) for f in ("low", "high"))
    if not low < high:
        raise ScenarioError(f"{where}.high", high, f"is an empty range (axis {key}): "
                            f"needs low ({low}) < high")
    if scale == "log" and low <= 0:
        raise ScenarioError(f"{where}.low", low, "must be positive on a log scale")
    return Axis(key, None, low=low, high=high, scale=scale, kind=kind)


def _spaced(start: float, stop: float, num: int, scale: str, where: str, key: str
            ) -> np.ndarray:
    if scale == "linear":
        return np.linspace(start, stop, num)
    if start <= 0 or stop <= 0:
        raise ScenarioError(where, key, f"log range needs start ({start}) and stop ({stop}) > 0")
    return np.geomspace(start, stop, num)


def _sampling(raw: Any, needed: bool) -> tuple[str, int, int] | None:
    if raw is None:
        if needed:
            raise ScenarioError("sampling", None, "is required when an axis has low/high "
                                "(method = 'lhs' or 'random', n, seed)")
        return None
    if not isinstance(raw, dict):
        raise ScenarioError("sampling", raw, "must be a table")
    _known(raw, SAMPLING_KEYS, "sampling")
    method = _typed(raw, "method", str, "lhs", "sampling")
    if method not in ("lhs", "random"):
        raise ScenarioError("sampling.method", method, "must be 'lhs' or 'random'")
    n = _typed(raw, "n", int, None, "sampling")
    if n is None or n < 1:
        raise ScenarioError("sampling.n", n, "must be a positive number of samples")
    return method, n, _typed(raw, "seed", int, 0, "sampling")


def sample_points(axes: tuple[Axis, ...], method: str, n: int, seed: int
                  ) -> list[dict[str, Any]]:
    """``n`` joint samples of the sampled axes, reproducible for ``seed``, within bounds."""
    sampled = [a for a in axes if a.values is None]
    if not sampled:
        return [{}]
    if method == "lhs":
        unit = qmc.LatinHypercube(d=len(sampled), seed=np.random.default_rng(seed)).random(n)
    else:
        unit = np.random.default_rng(seed).random((n, len(sampled)))
    points = []
    for row in unit:
        point = {}
        for u, a in zip(row, sampled, strict=True):
            if a.scale == "log":
                v = math.exp(math.log(a.low) + u * (math.log(a.high) - math.log(a.low)))
            else:
                v = a.low + u * (a.high - a.low)
            v = min(max(v, a.low), a.high)
            point[a.key] = int(round(v)) if a.kind is int else float(v)
        points.append(point)
    return points


def expand(axes: tuple[Axis, ...], sampling: tuple[str, int, int] | None, base_raw: dict,
           controllers: tuple[str, ...]) -> tuple[Case, ...]:
    """All cases, each validated as a complete scenario."""
    grid_axes = [a for a in axes if a.values is not None]
    points = sample_points(axes, *sampling) if sampling else [{}]
    cases, seen = [], set()
    for combo in itertools.product(*(a.values for a in grid_axes)):
        for point in points:
            given = dict(zip((a.key for a in grid_axes), combo, strict=True)) | point
            params = {a.key: given[a.key] for a in axes}
            case_id = _digest(params)[:12]
            if case_id in seen:  # e.g. two LHS points rounded to the same integer
                continue
            seen.add(case_id)
            cases.append(Case(case_id, params, _scenario(base_raw, params, controllers)))
    return tuple(cases)


def _scenario(base_raw: dict, params: dict[str, Any], controllers: tuple[str, ...]
              ) -> Scenario:
    raw = json.loads(json.dumps(base_raw))
    for key, value in params.items():
        apply_override(raw, key, value)
    raw["controllers"] = list(controllers)
    try:
        scenario = from_dict(Scenario, raw)
        validate(scenario)
    except ScenarioError as exc:
        raise ScenarioError(exc.key, exc.value, f"{exc.reason} (in the sweep case "
                            f"{_jsonable(params)})") from None
    return scenario


# --- small helpers ---------------------------------------------------------------------


def _known(raw: dict, known: tuple[str, ...], where: str) -> None:
    for key in raw:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(f"{where}.{key}" if where else key, raw[key],
                                f"unknown sweep key (known: {', '.join(known)}){hint}")


def _typed(raw: dict, key: str, kind: type | tuple, default: Any, where: str = "") -> Any:
    value = raw.get(key, default)
    if value is not default and (not isinstance(value, kind) or isinstance(value, bool)
                                 and kind is not bool):
        names = kind.__name__ if isinstance(kind, type) else "number"
        raise ScenarioError(f"{where}.{key}" if where else key, value, f"must be a {names}")
    return value


def _number(raw: dict, key: str, where: str) -> float:
    value = raw.get(key)
    if value is None:
        raise ScenarioError(f"{where}.{key}", None, "is required")
    return coerce(float, value, f"{where}.{key}")


def _unique(values: tuple, where: str, key: str) -> tuple:
    seen = [json.dumps(v) for v in values]
    for j, v in enumerate(seen):
        if v in seen[:j]:
            raise ScenarioError(where, values[j], f"appears twice on axis {key}")
    return values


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

"""Sweep axes: which scenario key, which values (grid, range or samples), checked early.

Every axis key is resolved against the :class:`scenarios.config.Scenario` schema and every
value coerced to the key's type before a case exists, so that a misspelt key, an empty
range or a value of the wrong type is one :class:`ScenarioError` naming it.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import types
import typing
from dataclasses import dataclass
from typing import Any

import numpy as np

from scenarios.config import Scenario
from scenarios.schema import ScenarioError
from scenarios.sweep.limits import MAX_CASES, check_count, check_seed, check_value

AXIS_KEYS = ("key", "values", "start", "stop", "num", "scale", "low", "high")
SAMPLING_KEYS = ("method", "n", "seed")
NOT_SWEEPABLE = ("name", "description", "controllers")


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
    if typing.get_origin(node) in (typing.Union, types.UnionType):  # X | None -> X
        node = next(a for a in typing.get_args(node) if a is not type(None))
    kind = typing.get_origin(node) or node  # list[float] -> list (not its element type)
    return list if kind is list else kind


def coerce(kind: type, value: Any, where: str) -> Any:
    """``value`` as the axis's type (ints accepted for floats), or a ScenarioError.

    Integers must fit a 64-bit Parquet column and strings be at most ``MAX_STRING`` long
    (see :mod:`scenarios.sweep.limits`).
    """
    if kind is float and isinstance(value, int | float) and not isinstance(value, bool):
        try:
            number = float(value)
        except OverflowError:  # an integer beyond any float
            number = math.inf
        if not math.isfinite(number):
            raise ScenarioError(where, value, "must be a finite number")
        return number
    if kind is int and isinstance(value, float) and value.is_integer():
        check_value(where, int(value))
        return int(value)
    if kind in (int, str, bool, list) and isinstance(value, kind) and not (
            kind is int and isinstance(value, bool)):
        check_value(where, value)
        return value
    name = {float: "a number", int: "an integer", str: "a string", bool: "true or false",
            list: "a list"}[kind]
    raise ScenarioError(where, value, f"must be {name} (the key's type)")


# --- axes and sampling -----------------------------------------------------------------


def parse_axis(raw: Any, i: int) -> Axis:
    where = f"axis[{i}]"
    if not isinstance(raw, dict):
        raise ScenarioError(where, raw, "must be a table ([[axis]] with key = ...)")
    known_keys(raw, AXIS_KEYS, where)
    key = typed(raw, "key", str, None, where)
    if key is None:
        raise ScenarioError(f"{where}.key", None, "is required")
    if key in NOT_SWEEPABLE:
        raise ScenarioError(f"{where}.key", key, "cannot be swept (list controllers in the "
                            "sweep's controllers)")
    kind = schema_leaf(key, f"{where}.key")
    scale = typed(raw, "scale", str, "linear", where)
    if scale not in ("linear", "log"):
        raise ScenarioError(f"{where}.scale", scale, "must be 'linear' or 'log'")
    forms = [name for name, fields in (("values", ("values",)), ("range", ("start", "stop",
             "num")), ("sampled", ("low", "high"))) if any(f in raw for f in fields)]
    if len(forms) != 1:
        raise ScenarioError(where, key, "needs exactly one of values = [...], start/stop/num "
                            f"or low/high (got {forms or 'none'})")
    if forms[0] == "values":
        values = typed(raw, "values", list, None, where)
        if not values:
            raise ScenarioError(f"{where}.values", values, f"is empty (axis {key})")
        check_count(f"{where}.values", len(values), MAX_CASES, "values on one axis")
        out = tuple(coerce(kind, v, f"{where}.values[{j}] ({key})") for j, v in
                    enumerate(values))
        return Axis(key, _unique(out, f"{where}.values", key), scale=scale, kind=kind)
    if kind not in (float, int):
        raise ScenarioError(f"{where}.key", key, f"is of type {kind.__name__}; ranges and "
                            "samples need a numeric key (list its values instead)")
    if forms[0] == "range":
        start, stop = (_number(raw, f, where) for f in ("start", "stop"))
        num = typed(raw, "num", int, None, where)
        if num is None or num < 1:
            raise ScenarioError(f"{where}.num", num, f"is an empty range (axis {key}): "
                                "num must be at least 1")
        check_count(f"{where}.num", num, MAX_CASES, "values on one axis")
        grid = _spaced(start, stop, num, scale, where, key)
        if kind is int:
            if np.any(np.abs(grid - np.round(grid)) > 1e-9):
                raise ScenarioError(where, key, f"is an integer key but start/stop/num give "
                                    f"non-integer values {list(np.round(grid, 4))}")
            values = tuple(int(round(v)) for v in grid)
            for j, v in enumerate(values):
                check_value(f"{where} ({key}) value {j}", v)
        else:
            values = tuple(float(v) for v in grid)
        return Axis(key, _unique(values, where, key), scale=scale, kind=kind)
    low, high = (_number(raw, f, where) for f in ("low", "high"))
    if not low < high:
        raise ScenarioError(f"{where}.high", high, f"is an empty range (axis {key}): "
                            f"needs low ({low}) < high")
    if scale == "log" and low <= 0:
        raise ScenarioError(f"{where}.low", low, "must be positive on a log scale")
    if kind is int:  # samples are rounded to integers: they must fit an int64 column
        for name, bound in (("low", low), ("high", high)):
            check_value(f"{where}.{name}", int(bound))
    return Axis(key, None, low=low, high=high, scale=scale, kind=kind)


def _spaced(start: float, stop: float, num: int, scale: str, where: str, key: str
            ) -> np.ndarray:
    if scale == "linear":
        return np.linspace(start, stop, num)
    if start <= 0 or stop <= 0:
        raise ScenarioError(where, key, f"log range needs start ({start}) and stop ({stop}) > 0")
    return np.geomspace(start, stop, num)


def parse_sampling(raw: Any, needed: bool) -> tuple[str, int, int] | None:
    if raw is None:
        if needed:
            raise ScenarioError("sampling", None, "is required when an axis has low/high "
                                "(method = 'lhs' or 'random', n, seed)")
        return None
    if not isinstance(raw, dict):
        raise ScenarioError("sampling", raw, "must be a table")
    known_keys(raw, SAMPLING_KEYS, "sampling")
    method = typed(raw, "method", str, "lhs", "sampling")
    if method not in ("lhs", "random"):
        raise ScenarioError("sampling.method", method, "must be 'lhs' or 'random'")
    n = typed(raw, "n", int, None, "sampling")
    if n is None or n < 1:
        raise ScenarioError("sampling.n", n, "must be a positive number of samples")
    check_count("sampling.n", n, MAX_CASES, "samples")
    seed = typed(raw, "seed", int, 0, "sampling")
    check_seed("sampling.seed", seed)
    return method, n, seed


def sample_points(axes: tuple[Axis, ...], method: str, n: int, seed: int
                  ) -> list[dict[str, Any]]:
    """``n`` joint samples of the sampled axes, reproducible for ``seed``, within bounds."""
    sampled = [a for a in axes if a.values is None]
    if not sampled:
        return [{}]
    if method == "lhs":
        from scipy.stats import qmc  # 0.5 s of import: only when a sweep samples LHS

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


# --- validation helpers ----------------------------------------------------------------


def known_keys(raw: dict, known: tuple[str, ...], where: str) -> None:
    for key in raw:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(f"{where}.{key}" if where else key, raw[key],
                                f"unknown sweep key (known: {', '.join(known)}){hint}")


def typed(raw: dict, key: str, kind: type | tuple, default: Any, where: str = "") -> Any:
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

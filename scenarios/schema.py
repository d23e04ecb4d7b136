"""Typed loading of nested dataclasses from plain dicts (TOML), with one clear error.

:func:`from_dict` walks a dataclass's fields and their type hints and converts a
TOML-like dict into instances, rejecting unknown keys (with a suggestion for a misspelt
one) and values of the wrong type. Every error is a :class:`ScenarioError` naming the
dotted key and the value.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from typing import Any

from robots.errors import ConfigError


class ScenarioError(ConfigError):
    """A scenario value is missing, unknown, of the wrong type or out of range
    (``key`` is the dotted key, e.g. ``"plant.object_mass"``)."""


_MISSING = object()


def from_dict(cls: type, data: Any, prefix: str = "") -> Any:
    """Build dataclass ``cls`` from ``data``; nested dataclasses come from sub-tables."""
    if not isinstance(data, dict):
        raise ScenarioError(prefix or "<file>", data, "must be a table")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(_join(prefix, key), data[key],
                                f"unknown key (known: {', '.join(sorted(fields))}){hint}")
    kwargs = {}
    for name, field in fields.items():
        key = _join(prefix, name)
        value = data.get(name, _MISSING)
        if value is _MISSING:
            no_default = field.default is dataclasses.MISSING
            if no_default and field.default_factory is dataclasses.MISSING:
                raise ScenarioError(key, None, "is required")
            continue
        kwargs[name] = _convert(hints[name], value, key)
    return cls(**kwargs)


def to_dict(obj: Any) -> Any:
    """Plain-dict (TOML/JSON-friendly) form of a dataclass tree."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, list | tuple):
        return [to_dict(x) for x in obj]
    return obj


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _convert(hint: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None and len(args) < len(typing.get_args(hint)):
            return None
        if len(args) == 1:  # X | None: X's own error, which names the entry (key[i][j])
            return _convert(args[0], value, key)
        errors = []
        for arg in args:
            try:
                return _convert(arg, value, key)
            except ScenarioError as exc:
                errors.append(exc.reason)
        raise ScenarioError(key, value, " or ".join(errors))
    if dataclasses.is_dataclass(hint):
        return from_dict(hint, value, key)
    if origin is dict:  # a table of numbers by name (e.g. joint positions)
        if not isinstance(value, dict):
            raise ScenarioError(key, value, "must be a table of numbers by name, e.g. "
                                "{ joint1 = 0.3 }")
        _, item = typing.get_args(hint)
        return {name: _convert(item, v, _join(key, name)) for name, v in value.items()}
    if origin is list:
        (item,) = typing.get_args(hint)
        if not isinstance(value, list):
            raise ScenarioError(key, value, f"must be {_described(hint)}")
        if typing.get_origin(item) is list:  # a matrix: say so when a row is not a list
            for i, v in enumerate(value):
                if not isinstance(v, list):
                    raise ScenarioError(key, value, f"must be {_described(hint)}; its entry "
                                        f"[{i}] = {v!r} is not a row (a list)")
        return [_convert(item, v, f"{key}[{i}]") for i, v in enumerate(value)]
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(key, value, "must be a number")
        try:
            return float(value)
        except OverflowError:  # an integer beyond the doubles (about 1.8e308)
            raise ScenarioError(key, value, "is too large for a number (at most about "
                                "1.8e308)") from None
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(key, value, "must be an integer")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(key, value, "must be true or false")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(key, value, "must be a string")
        return value
    raise TypeError(f"unsupported schema type {hint!r} for {key}")  # programming error


def _described(hint: Any) -> str:
    """What a list type expects, for a message: ``a list of numbers``; a list of lists
    is a matrix (``a matrix: a list of rows, each a list of numbers, e.g. ...``)."""
    (item,) = typing.get_args(hint)
    if typing.get_origin(item) is list:
        example = "[[1.0, 2.0], [3.0, 4.0]]" if typing.get_args(item)[0] is float else \
            "[[...], [...]]"
        return f"a matrix: a list of rows, each {_described(item)} (e.g. {example})"
    return f"a list of {_name(item)}"


def _name(hint: Any) -> str:
    if typing.get_origin(hint) is list:
        return f"lists of {_name(typing.get_args(hint)[0])}"
    return {float: "numbers", int: "integers", str: "strings", bool: "booleans"}.get(
        hint, str(hint))

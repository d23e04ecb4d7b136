"""The scenario schema walked once, for the tests that check every key of it."""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any

from scenarios.config import Scenario


def _unwrap_optional(hint: Any) -> Any:
    """``X | None`` -> X; anything else unchanged."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return hint


def schema_leaves(cls: type = Scenario, prefix: str = "") -> dict[str, tuple[Any, Any]]:
    """Dotted leaf key -> (type hint without ``| None``, default value) of the schema."""
    leaves: dict[str, tuple[Any, Any]] = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        hint = _unwrap_optional(hints[f.name])
        if dataclasses.is_dataclass(hint):
            leaves |= schema_leaves(hint, f"{key}.")
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        else:
            default = f.default_factory()  # type: ignore[misc]
        leaves[key] = (hint, default)
    return leaves

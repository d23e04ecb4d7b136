"""Writing a resolved :class:`~scenarios.config.Scenario` back as a TOML scenario file.

:func:`scenario_to_toml` is the inverse of reading a file: the text it returns is a
scenario file that ``l1wbc run FILE`` accepts and that loads to an equal scenario,
``from_dict(Scenario, tomllib.loads(scenario_to_toml(s))) == s``. Every key is written
(the file is *resolved*: it states each default too), except optional keys whose value
is None, which are left out, since TOML has no null and an absent key reads back as
None. Floats are written with :func:`repr`, the shortest text that reads back to the
same double, so no precision is lost.

The standard library only reads TOML (:mod:`tomllib`), so the writer is hand-made for
the value types the schema uses: str, bool, int, float, lists (of lists) of those, tables
of numbers by name as inline tables, nested dataclasses as ``[table]`` /
``[table.sub]`` headers, and lists of dataclasses (``[[gait.velocity]]``) as arrays of
inline tables.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

from scenarios.config import Scenario

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")
_ESCAPES = {"\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r", '"': '\\"',
            "\\": "\\\\"}


def scenario_to_toml(s: Scenario, comment: str | None = None) -> str:
    """The fully resolved scenario ``s`` as TOML text (see the module docstring).

    Args:
        s: the scenario to write.
        comment: optional text written first as ``#`` comment lines (e.g. how the file
            was made); it does not change what the file loads to.

    Raises:
        ValueError: a value the schema cannot hold (None for a key whose default is not
            None, or a type TOML cannot express).
    """
    lines = [f"# {line}".rstrip() for line in comment.splitlines()] if comment else []
    _table(s, (), lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _table(obj: Any, path: tuple[str, ...], lines: list[str]) -> None:
    """Append table ``path`` of ``obj``: its header, its plain keys, then its sub-tables."""
    if path:
        lines.append("")
        lines.append("[" + ".".join(_key(p) for p in path) + "]")
    subtables = []
    for name, value in _written(obj, ".".join(path)):
        if dataclasses.is_dataclass(value):
            subtables.append((name, value))
        else:
            lines.append(f"{_key(name)} = {_value(value, '.'.join((*path, name)))}")
    for name, value in subtables:
        _table(value, (*path, name), lines)


def _written(obj: Any, prefix: str) -> list[tuple[str, Any]]:
    """(name, value) of the fields of dataclass ``obj`` that its table writes: a None is
    left out (an absent key reads back as None), refused where the default is not None
    (omission would read back as the default); ``prefix``: the table's dotted key."""
    out = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if value is None:
            if f.default is not None:
                dotted = f"{prefix}.{f.name}" if prefix else f.name
                raise ValueError(f"{dotted} is None, but an absent key means "
                                 f"{f.default!r}")
            continue
        out.append((f.name, value))
    return out


def _key(name: str) -> str:
    """A TOML key: bare when it may be, else a quoted string."""
    return name if _BARE_KEY.match(name) else _string(name)


def _string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for ch in text:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _value(value: Any, key: str) -> str:
    """One TOML value (inline: strings, booleans, integers, floats, arrays)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)  # shortest round-tripping form, e.g. 1e-05, 0.1, -0.0
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v, f"{key}[{i}]") for i, v in enumerate(value)) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(v, f'{key}.{k}')}"
                                for k, v in value.items()) + " }"
    if dataclasses.is_dataclass(value):  # an entry of a list of tables, inline
        return _value(dict(_written(value, key)), key)
    raise ValueError(f"{key} = {value!r}: type {type(value).__name__} has no TOML form here")

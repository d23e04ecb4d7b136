"""The one base class of every configuration error in the package.

It lives in the lowest layer (``robots``) so that every other layer can raise a subclass
without importing an upper one. A configuration error names the field the user set, the
value, and what is wrong; the command line prints it as one line and exits with code 2.
"""

from __future__ import annotations

import reprlib

MAX_QUOTED = 300
"""A value or key quoted in a message is cut to about this many characters; nested
values show at most 6 levels (a file may hold a 5000-level table or a 5000-digit
integer, whose plain ``repr`` fails or fills a screen)."""
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 6, 40, 40, 20
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = MAX_QUOTED, MAX_QUOTED, 60


class ConfigError(ValueError):
    """A user-supplied value is missing, unknown, of the wrong type or out of range.

    Attributes:
        key: dotted name of the field, as the user writes it (``"plant.object_mass"``,
            ``"controller.allocator"``, or a design parameter such as ``"a_m"``).
        value: the offending value.
        reason: what is wrong with it.
    """

    def __init__(self, key: str, value: object, reason: str) -> None:
        self.key, self.value, self.reason = key, value, reason
        super().__init__(f"{shown(key)} = {quoted(value)}: {reason}")

    @property
    def field(self) -> str:
        """Same as :attr:`key` (the name used by the design and allocator layers)."""
        return self.key

    def __reduce__(self):  # keep pickling (Dask, process pools) working with 3 arguments
        return (type(self), (self.key, self.value, self.reason))


def close_matches(name: str, choices: list[str] | tuple[str, ...], n: int = 3) -> str:
    """``"; did you mean 'a' or 'b'?"`` for the nearest ``choices``, or ``""``."""
    import difflib

    close = difflib.get_close_matches(name, list(choices), n=n)
    if not close:
        return ""
    return "; did you mean " + " or ".join(repr(c) for c in close) + "?"


def quoted(value: object) -> str:
    """``repr(value)`` for a message: cut (:data:`MAX_QUOTED`), and never failing (an
    integer too long to print, a structure too deep to walk)."""
    try:
        text = _REPR.repr(value)
    except (ValueError, RecursionError, OverflowError):
        return f"<a {type(value).__name__} too large to show>"
    return text if len(text) <= MAX_QUOTED else f"{text[:MAX_QUOTED - 3]}..."


def shown(text: str) -> str:
    """``text`` cut to :data:`MAX_QUOTED` characters (``...`` marks the cut)."""
    text = str(text)
    return text if len(text) <= MAX_QUOTED else f"{text[:MAX_QUOTED - 3]}..."


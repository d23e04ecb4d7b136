"""The one error type an invalid L1 design raises."""

from __future__ import annotations


class L1DesignError(ValueError):
    """An L1 design parameter is invalid.

    Attributes:
        field: the parameter's name (as used in scenario files, e.g. ``"a_m"``).
        value: the offending value.
        reason: what is wrong with it.
    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field} = {value!r}: {reason}")

"""Upper bounds on every count and size in a sweep file, checked before anything is allocated.

A sweep file is input: a value that passes validation must be one the sweep can finish
with. So every size is bounded by what one machine can validate, hold and write, and every
integer that ends up in a Parquet column must fit the writer's 64-bit integer type. Each
check raises :class:`scenarios.schema.ScenarioError` naming the key.

=====================  ==============  =====================================================
bound                  value           why
=====================  ==============  =====================================================
``MAX_FILE_BYTES``     1 MiB           the TOML text itself (read before it is parsed)
``MAX_CASES``          100 000         cases after expansion; each is validated as a full
                                       scenario (about 2 ms and 4 kB each) before any runs
``MAX_ROWS``           1 000 000       cases x controllers (one result row each)
``MAX_CONTROLLERS``    64              entries of ``controllers``
``MAX_AXES``           32              ``[[axis]]`` tables
``MAX_OVERRIDES``      1 000           keys of ``[set]``
``MAX_STRING``         4 096           characters of any string value
``MAX_NAME``           200             characters of the sweep's ``name``
``MAX_TIMEOUT_S``      7 days          ``timeout_s`` (finite, > 0)
``INT64``              -2**63..2**63-1 integers: axis values, ``set`` values, seeds
=====================  ==============  =====================================================

``values``, ``num`` and ``sampling.n`` are each bounded by ``MAX_CASES``, and the product
of the axis lengths (times ``sampling.n``) is checked before the cases are built.
"""

from __future__ import annotations

import math
from typing import Any

from scenarios.schema import ScenarioError

MAX_FILE_BYTES = 1 << 20
MAX_CASES = 100_000
MAX_ROWS = 1_000_000
MAX_CONTROLLERS = 64
MAX_AXES = 32
MAX_OVERRIDES = 1_000
MAX_STRING = 4_096
MAX_NAME = 200
MAX_TIMEOUT_S = 7 * 24 * 3600.0
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


def check_count(where: str, value: int, limit: int, what: str) -> None:
    """Reject ``value`` (a count of ``what``) above ``limit``."""
    if value > limit:
        raise ScenarioError(where, value, f"is too large: at most {limit:,} {what} "
                            "(see scenarios.sweep.limits)")


def check_value(where: str, value: Any) -> None:
    """Reject integers outside int64 and over-long strings, also inside lists."""
    if isinstance(value, bool):
        return
    if isinstance(value, int) and not INT64_MIN <= value <= INT64_MAX:
        raise ScenarioError(where, value, "does not fit a 64-bit integer "
                            f"({INT64_MIN}..{INT64_MAX})")
    if isinstance(value, str) and len(value) > MAX_STRING:
        raise ScenarioError(where, value[:40] + "...", f"is longer than {MAX_STRING} "
                            "characters")
    if isinstance(value, list):
        for i, item in enumerate(value):
            check_value(f"{where}[{i}]", item)


def check_seed(where: str, value: int) -> None:
    """A random seed: an integer in 0..2**63-1."""
    if not 0 <= value <= INT64_MAX:
        raise ScenarioError(where, value, f"must be an integer in 0..{INT64_MAX}")


def check_timeout(value: float) -> None:
    """``timeout_s``: finite, positive and at most ``MAX_TIMEOUT_S``."""
    if not (-math.inf < value <= MAX_TIMEOUT_S and value > 0):  # False for NaN
        raise ScenarioError("timeout_s", value, "must be a finite number of seconds in "
                            f"(0, {MAX_TIMEOUT_S:g}]")

"""How often a run says that something failed: the first time as a warning, then quietly.

A failure that repeats every tick (a QP that stays infeasible) or every replan (a force
MPC that cannot meet its constraints) is logged once at WARNING, with what to read; the
later ones go to DEBUG and are counted, and the run's summary gives the count, the first
time and the status (``scenarios.metrics``).
"""

from __future__ import annotations

import logging

LATER_FAILURES = " (later failures of this run are logged at DEBUG level and counted)"
"""Appended to the first failure's message."""


def failure_level(count: int) -> int:
    """The log level of a run's ``count``-th failure: WARNING for the first, DEBUG after
    (a run's warnings give the count, the first time and the status, once)."""
    return logging.WARNING if count <= 1 else logging.DEBUG

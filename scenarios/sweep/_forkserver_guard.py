"""Preloaded (first) by the local engine's forkserver: it dies with the sweep that started it.

Importing this module anywhere else does nothing; see :mod:`scenarios.sweep.lifeline`.
"""

from scenarios.sweep.lifeline import guard_forkserver

guard_forkserver()

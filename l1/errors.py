"""The error an invalid L1 design raises."""

from __future__ import annotations

from robots.errors import ConfigError


class L1DesignError(ConfigError):
    """An L1 design parameter is invalid (``field`` names it, e.g. ``"a_m"``)."""

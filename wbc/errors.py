"""The error a bad allocator or solver specification raises."""

from __future__ import annotations

from robots.errors import ConfigError


class AllocatorSpecError(ConfigError):
    """``controller.allocator`` or ``controller.qp_solver`` names nothing usable."""

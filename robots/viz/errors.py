"""The visualization's exceptions: one type per failure a user can act on.

Every error carries one readable message; callers (the CLI) print ``str(err)`` and keep
the simulation result, which never depends on the viewer.
"""

from __future__ import annotations


class VizError(RuntimeError):
    """Base class: the visualization failed (the simulation itself is unaffected)."""


class MeshcatNotInstalledError(VizError, ImportError):
    """The ``meshcat`` package cannot be imported."""


class PortInUseError(VizError, OSError):
    """A port the meshcat server was asked to bind is already taken."""


class ViewerAddressError(VizError, ValueError):
    """The host or port given for the viewer is unusable: bad input, not a viewer fault.

    A :class:`ValueError` too, so a caller can treat it as bad input (exit 2) rather than
    as a failure of the viewer.
    """


class InvalidPortError(ViewerAddressError):
    """A port outside 1..65535 (or not an integer)."""


class BadHostError(ViewerAddressError):
    """A host name that does not resolve, or an address that is not one of this machine's."""


class ServerStartTimeout(VizError, TimeoutError):
    """The meshcat server did not report its URLs within the timeout."""


class ServerGoneError(VizError, ConnectionError):
    """The meshcat server stopped answering while we were sending to it."""


def require_meshcat():
    """Import and return the ``meshcat`` module, or raise :class:`MeshcatNotInstalledError`."""
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
        import meshcat.transformations
        import meshcat.visualizer  # noqa: F401
    except ImportError as err:
        raise MeshcatNotInstalledError(
            f"meshcat is not installed ({err}); install it with `pip install meshcat` "
            "to use the viewer (simulations run without it)"
        ) from err
    return meshcat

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
    """A port the meshcat server was asked to bind is already taken.

    Attributes:
        which: ``"web"`` (the page, ``l1wbc run --viz-port``) or ``"zmq"`` (the command
            socket on 127.0.0.1).
        port: the port that was taken.
    """

    which: str = ""
    port: int | None = None

    @classmethod
    def taken(cls, which: str, port: int | str) -> PortInUseError:
        """The error for ``port`` already being in use, with what to pass instead: the
        CLI's ``--viz-port PORT`` for the web port, the API's ``port=`` / ``zmq_port=``."""
        if which == "web":
            message = (f"meshcat server: web port {port} is already in use (by another viewer "
                       "or program); pass another port: `--viz-port PORT` on the command "
                       f"line (e.g. `l1wbc run ... --viz --viz-port {_next(port)}`), or "
                       "`port=PORT` to start_server from Python (port=None picks a free one)")
        else:
            message = (f"meshcat server: zmq port {port} is already in use (the viewer's "
                       "command socket), probably by another meshcat server or `l1wbc run "
                       "--viz`; stop "
                       "that one, or from Python pass start_server `zmq_port=PORT` "
                       "(zmq_port=None picks a free one) or `reuse=True` to use it")
        err = cls(message)
        err.which = which
        err.port = int(port) if str(port).isdigit() else None
        return err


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


def _next(port: int | str) -> int | str:
    """A port to suggest instead of ``port``: the next one (or 7001 if it is not a number)."""
    return int(port) + 1 if str(port).isdigit() and int(port) < 65535 else 7001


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

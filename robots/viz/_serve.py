"""Entry point of the managed meshcat server: ``python -m robots.viz._serve``.

meshcat 0.3.2's ``meshcat-server`` has no host option and its tornado web server calls
``listen(port)`` without an address, i.e. it listens on all interfaces. This wrapper
runs the same bridge but binds the web port to ``--host`` (default 127.0.0.1) and the
ZMQ command socket always to 127.0.0.1. It prints ``zmq_url=...`` and ``web_url=...``
like ``meshcat-server`` does, or one ``error=...`` line and exits with status 3:

* ``error=port_in_use web|zmq PORT reason``: the port is taken;
* ``error=bad_host web HOST reason``: the host does not resolve or is not an address of
  this machine;
* ``error=cannot_bind web|zmq PORT reason``: any other bind failure.

With ``--parent-pid`` the server dies with that process however it dies: the kernel kills
it (``PR_SET_PDEATHSIG``, Linux, with ``--die-with-parent``) and a watchdog thread exits
as soon as the process is gone (a ``pidfd``, else polling), so its ports are freed.
"""

from __future__ import annotations

import argparse
import errno
import functools
import os
import select
import signal
import socket
import sys
import threading
import time

EXIT_PORT_IN_USE = 3
EXIT_ORPHANED = 70
PR_SET_PDEATHSIG = 1
POLL_S = 0.25


def _parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1", help="web server address to bind")
    parser.add_argument("--port", type=int, default=None, help="web port (default: first free"
                        " from 7000)")
    parser.add_argument("--zmq-port", type=int, default=None, help="ZMQ port on 127.0.0.1"
                        " (default: first free from 6000)")
    parser.add_argument("--parent-pid", type=int, default=None,
                        help="exit as soon as this process has exited")
    parser.add_argument("--die-with-parent", action="store_true",
                        help="also have the kernel kill this server when its parent exits "
                        "(Linux; the parent must be --parent-pid)")
    return parser.parse_args(argv)


def _die_with(pid: int, kernel: bool) -> None:
    """Exit when process ``pid`` exits: kernel signal (``kernel``, Linux) and a watchdog."""
    if kernel and sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL),
                                                    0, 0, 0)
        except (OSError, AttributeError):
            pass
        if os.getppid() != pid:  # the parent died before the request
            os._exit(EXIT_ORPHANED)
    try:
        fd: int | None = os.pidfd_open(pid)
    except ProcessLookupError:
        os._exit(EXIT_ORPHANED)
    except (AttributeError, OSError):
        fd = None

    def alive() -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
        return True

    def run() -> None:
        if fd is not None:
            select.select([fd], [], [])
        else:
            while alive():
                time.sleep(POLL_S)
        os._exit(EXIT_ORPHANED)

    threading.Thread(target=run, name="l1wbc-viz-watch", daemon=True).start()


def _check_host(host: str) -> None:
    """Raise the OSError of binding ``host`` (any free port); all interfaces always pass."""
    if host in ("", "0.0.0.0", "::"):
        return
    for family, kind, proto, _, address in socket.getaddrinfo(host, 0,
                                                              type=socket.SOCK_STREAM):
        with socket.socket(family, kind, proto) as sock:
            sock.bind(address)
        return


def _bind_error(which: str, port: int | None, host: str, err: BaseException) -> str:
    """The ``error=...`` line for a failure to bind ``which`` (web or zmq)."""
    reason = str(err).replace("\n", " ")
    code = getattr(err, "errno", None)
    if isinstance(err, socket.gaierror) or code == errno.EADDRNOTAVAIL:
        return f"error=bad_host {which} {host} {reason}"
    if code == errno.EADDRINUSE or "in use" in reason.lower():
        return f"error=port_in_use {which} {port} {reason}"
    return f"error=cannot_bind {which} {port} {reason}"


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    if args.parent_pid is not None:
        _die_with(args.parent_pid, args.die_with_parent)
    import zmq
    from meshcat.servers import zmqserver

    class Bridge(zmqserver.ZMQWebSocketBridge):
        """The meshcat bridge with its web server bound to ``args.host`` only."""

        def make_app(self):
            app = super().make_app()
            app.listen = functools.partial(type(app).listen, app, address=args.host)
            return app

    try:  # the host first: meshcat would try 1000 ports on an address it cannot bind
        _check_host(args.host)
    except OSError as err:
        print(_bind_error("web", args.port, args.host, err), flush=True)
        return EXIT_PORT_IN_USE
    zmq_url = None if args.zmq_port is None else f"tcp://127.0.0.1:{args.zmq_port}"
    try:
        # host sets the ZMQ address (when auto-picked) and the printed URL; the web
        # server's own address is the one bound in make_app above.
        bridge = Bridge(zmq_url=zmq_url, host="127.0.0.1", port=args.port)
    except (OSError, OverflowError, zmq.error.ZMQError) as err:
        which = "zmq" if isinstance(err, zmq.error.ZMQError) else "web"
        port = args.zmq_port if which == "zmq" else args.port
        print(_bind_error(which, port, args.host, err), flush=True)
        return EXIT_PORT_IN_USE
    shown_host = "127.0.0.1" if args.host in ("", "0.0.0.0", "::") else args.host
    bridge.web_url = f"http://{shown_host}:{bridge.fileserver_port}/static/"
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    print(f"web_host={args.host}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())

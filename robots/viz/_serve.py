"""Entry point of the managed meshcat server: ``python -m robots.viz._serve``.

meshcat 0.3.2's ``meshcat-server`` has no host option and its tornado web server calls
``listen(port)`` without an address, i.e. it listens on all interfaces. This wrapper
runs the same bridge but binds the web port to ``--host`` (default 127.0.0.1) and the
ZMQ command socket always to 127.0.0.1. It prints ``zmq_url=...`` and ``web_url=...``
like ``meshcat-server`` does, or one ``error=...`` line and exits with status 3.
"""

from __future__ import annotations

import argparse
import functools
import sys

EXIT_PORT_IN_USE = 3


def _parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1", help="web server address to bind")
    parser.add_argument("--port", type=int, default=None, help="web port (default: first free"
                        " from 7000)")
    parser.add_argument("--zmq-port", type=int, default=None, help="ZMQ port on 127.0.0.1"
                        " (default: first free from 6000)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    import zmq
    from meshcat.servers import zmqserver

    class Bridge(zmqserver.ZMQWebSocketBridge):
        """The meshcat bridge with its web server bound to ``args.host`` only."""

        def make_app(self):
            app = super().make_app()
            app.listen = functools.partial(type(app).listen, app, address=args.host)
            return app

    zmq_url = None if args.zmq_port is None else f"tcp://127.0.0.1:{args.zmq_port}"
    try:
        # host sets the ZMQ address (when auto-picked) and the printed URL; the web
        # server's own address is the one bound in make_app above.
        bridge = Bridge(zmq_url=zmq_url, host="127.0.0.1", port=args.port)
    except (OSError, zmq.error.ZMQError) as err:
        which = "zmq" if isinstance(err, zmq.error.ZMQError) else "web"
        port = args.zmq_port if which == "zmq" else args.port
        print(f"error=port_in_use {which} {port} {err}", flush=True)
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

"""A meshcat server that we own: a subprocess with its output in a log file.

``meshcat.Visualizer()`` without ``zmq_url`` starts a server whose stdout pipe nobody
reads (it eventually blocks) and whose web port listens on every interface. Here the
server runs ``python -m robots.viz._serve`` instead: stdout and stderr go to a log file,
the web port is bound to ``host`` (127.0.0.1 unless a host is given explicitly) and the
ZMQ command port always to 127.0.0.1.

The host and ports are checked before the server starts (:func:`check_address`: a port in
1..65535, a host that resolves; for ``l1wbc run --viz`` also a host of this machine and a
free port, by binding them once before the simulation), and the server dies with the
process that started it, however that process dies (``_serve --parent-pid``: a kernel
parent-death signal and a watchdog), so a killed ``l1wbc run --viz`` never leaves a
server holding its ports.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from robots.viz.errors import (
    BadHostError,
    InvalidPortError,
    PortInUseError,
    ServerGoneError,
    ServerStartTimeout,
    VizError,
    require_meshcat,
)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 7000
DEFAULT_ZMQ_PORT = 6000
ZMQ_TIMEOUT_MS = 5000
"""How long one command may wait for the server's reply before :class:`ServerGoneError`."""
PORT_RANGE = (1, 65535)
ALL_INTERFACES = ("", "0.0.0.0", "::")


def check_address(host: str = DEFAULT_HOST, port: int | None = DEFAULT_PORT,
                  zmq_port: int | None = DEFAULT_ZMQ_PORT, *, bind: bool = False) -> None:
    """Check the viewer's host and ports as given, before anything starts.

    With ``bind`` a socket is bound to ``host:port`` (and the zmq port on 127.0.0.1) and
    closed again, as the server will bind them: an address that is not this machine's,
    or a port another program holds, is found here (``l1wbc run --viz`` does this before
    its simulation) rather than once the server starts. Without it only the values are
    checked (a server to be reused holds its ports).

    Raises:
        InvalidPortError: a port that is not an integer in 1..65535 (None: pick one).
        BadHostError: a host that is not a string, does not resolve, or (``bind``) is not
            an address of this machine.
        PortInUseError: (``bind``) a port that is already taken.
        VizError: (``bind``) any other failure to bind (e.g. a privileged port).
    """
    for what, value in (("port", port), ("zmq port", zmq_port)):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int) or not (
                PORT_RANGE[0] <= value <= PORT_RANGE[1]):
            raise InvalidPortError(f"viewer {what} {value!r} is not a TCP port (an integer "
                                   f"in {PORT_RANGE[0]}..{PORT_RANGE[1]})")
    if not isinstance(host, str):
        raise BadHostError(f"viewer host {host!r} is not a host name or address")
    if host not in ALL_INTERFACES:
        try:
            socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
        except (socket.gaierror, UnicodeError, ValueError) as err:
            reason = getattr(err, "strerror", None) or str(err)
            raise BadHostError(f"viewer host {host!r} does not resolve ({reason}); give an "
                               "address of this machine, e.g. 127.0.0.1") from None
    if bind:
        _try_bind(host, port, "web")
        if zmq_port is not None:
            _try_bind("127.0.0.1", zmq_port, "zmq")


def _try_bind(host: str, port: int | None, which: str) -> None:
    """Bind a TCP socket to ``host:port`` (any free port for None) and close it, the way
    the server's web (tornado) or zmq socket binds; the viewer error for a failure."""
    try:
        infos = socket.getaddrinfo(host or None, port or 0, type=socket.SOCK_STREAM,
                                   flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError, ValueError) as err:
        raise BadHostError(f"viewer host {host!r} does not resolve ({err}); give an "
                           "address of this machine, e.g. 127.0.0.1") from None
    family, kind, proto, _, address = infos[0]
    try:
        with socket.socket(family, kind, proto) as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as tornado does
            sock.bind(address)
    except OSError as err:
        if err.errno == errno.EADDRINUSE:
            raise PortInUseError.taken(which, port) from None
        if err.errno == errno.EADDRNOTAVAIL:
            raise BadHostError(f"viewer host {host!r} is not an address of this machine "
                               f"({err.strerror}); give one of its addresses, e.g. "
                               "127.0.0.1, or 0.0.0.0 for all of them") from None
        raise VizError(f"cannot bind the viewer's {which} port {port} on {host!r} "
                       f"({err.strerror})") from None


@dataclass
class MeshcatServer:
    """A running meshcat server.

    Attributes:
        web_url: the page to open in a browser (``http://host:port/static/``).
        zmq_url: the command socket (``tcp://127.0.0.1:port``).
        host: the address the web server is bound to.
        log_path: the server's combined stdout/stderr (None for a reused server).
        process: our subprocess, or None when we connected to a server started elsewhere.
    """

    web_url: str
    zmq_url: str
    host: str = DEFAULT_HOST
    log_path: Path | None = None
    process: subprocess.Popen | None = field(default=None, repr=False)

    @property
    def owned(self) -> bool:
        """True when this object started the server (and :meth:`stop` ends it)."""
        return self.process is not None

    @property
    def web_port(self) -> int:
        """The web server's TCP port."""
        return int(self.web_url.rstrip("/").split(":")[-1].split("/")[0])

    @property
    def pid(self) -> int | None:
        """Process id of our server subprocess (None when reused)."""
        return None if self.process is None else self.process.pid

    def alive(self) -> bool:
        """True while the server answers a ``url`` request."""
        return _ask_url(self.zmq_url, timeout_ms=1000) is not None

    def visualizer(self):
        """A ``meshcat.Visualizer`` connected to this server (commands time out)."""
        return connect(self.zmq_url)

    def stop(self, timeout: float = 5.0) -> None:
        """Terminate our subprocess (SIGTERM, then SIGKILL after ``timeout`` s)."""
        proc, self.process = self.process, None
        if proc is None or proc.poll() is not None:
            return
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout)

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def start_server(
    host: str = DEFAULT_HOST,
    port: int | None = DEFAULT_PORT,
    zmq_port: int | None = DEFAULT_ZMQ_PORT,
    reuse: bool = False,
    log_path: str | Path | None = None,
    timeout: float = 15.0,
) -> MeshcatServer:
    """Start (or, with ``reuse``, find) a meshcat server.

    Args:
        host: web server address; anything but 127.0.0.1 exposes the viewer to the network
            and must be asked for explicitly.
        port: web port; None picks the first free port from 7000.
        zmq_port: command port on 127.0.0.1; None picks the first free port from 6000.
        reuse: first try a server already answering on ``zmq_port`` and return it
            (not owned: :meth:`MeshcatServer.stop` leaves it running).
        log_path: where the server's output goes (default: a new file in the temp dir).
        timeout: seconds to wait for the server to report its URLs.

    Raises:
        InvalidPortError, BadHostError (both ValueError: bad input, checked first),
        MeshcatNotInstalledError, PortInUseError, ServerStartTimeout, VizError.
    """
    check_address(host, port, zmq_port)  # the server itself reports what it cannot bind
    require_meshcat()
    if reuse and zmq_port is not None:
        zmq_url = f"tcp://127.0.0.1:{zmq_port}"
        web_url = _ask_url(zmq_url, timeout_ms=1000)
        if web_url is not None:
            return MeshcatServer(web_url=web_url, zmq_url=zmq_url, host=_host_of(web_url))
    if log_path is None:
        fd, name = tempfile.mkstemp(prefix="l1wbc-meshcat-", suffix=".log")
        os.close(fd)
        log_path = Path(name)
    log_path = Path(log_path)
    cmd = [sys.executable, "-u", "-m", "robots.viz._serve", "--host", host,
           "--parent-pid", str(os.getpid())]
    if threading.current_thread() is threading.main_thread():
        # PR_SET_PDEATHSIG fires when the forking *thread* ends: only the main thread lives
        # as long as the process; from other threads the server's watchdog alone acts.
        cmd.append("--die-with-parent")
    if port is not None:
        cmd += ["--port", str(port)]
    if zmq_port is not None:
        cmd += ["--zmq-port", str(zmq_port)]
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    with open(log_path, "ab") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=env, start_new_session=True)
    server = MeshcatServer(web_url="", zmq_url="", host=host, log_path=log_path, process=proc)
    try:
        fields = _wait_for_urls(proc, log_path, timeout)
    except BaseException:
        server.stop(timeout=2.0)
        raise
    server.web_url, server.zmq_url = fields["web_url"], fields["zmq_url"]
    return server


def _wait_for_urls(proc: subprocess.Popen, log_path: Path, timeout: float) -> dict[str, str]:
    deadline = time.monotonic() + timeout
    while True:
        text = log_path.read_text(errors="replace")
        fields = dict(line.split("=", 1) for line in text.splitlines()
                      if line.split("=", 1)[0] in ("zmq_url", "web_url", "error"))
        if "error" in fields:
            _raise_start_error(fields["error"])
        if "zmq_url" in fields and "web_url" in fields:
            return fields
        if proc.poll() is not None:
            tail = "\n".join(text.splitlines()[-8:])
            raise VizError(f"meshcat server exited with status {proc.returncode} before it "
                           f"started; log {log_path}:\n{tail}")
        if time.monotonic() > deadline:
            raise ServerStartTimeout(
                f"meshcat server did not start within {timeout:g} s (log: {log_path})")
        time.sleep(0.05)


def _raise_start_error(line: str) -> None:
    """Raise the error type for the server's ``error=KIND WHICH WHAT REASON`` line."""
    kind, which, what, *rest = (line.split(maxsplit=3) + ["", "", ""])[:4]
    reason = rest[0] if rest else ""
    if kind == "port_in_use":
        raise PortInUseError.taken(which, what)
    if kind == "bad_host":
        raise BadHostError(f"meshcat server: cannot listen on viewer host {what!r} "
                           f"({reason}); give an address of this machine, e.g. 127.0.0.1")
    raise VizError(f"meshcat server: cannot bind the {which} port {what} ({reason})")


def _host_of(url: str) -> str:
    return url.split("//", 1)[-1].split("/", 1)[0].rsplit(":", 1)[0]


def _ask_url(zmq_url: str, timeout_ms: int) -> str | None:
    """The web URL a server at ``zmq_url`` reports, or None if nothing answers."""
    import zmq

    sock = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, timeout_ms)
    sock.setsockopt(zmq.SNDTIMEO, timeout_ms)
    try:
        sock.connect(zmq_url)
        sock.send(b"url")
        return sock.recv().decode("utf-8")
    except zmq.error.ZMQError:
        return None
    finally:
        sock.close()


def connect(target: MeshcatServer | str):
    """A ``meshcat.Visualizer`` on a server (or zmq URL) whose commands time out.

    A command unanswered for ``ZMQ_TIMEOUT_MS`` raises :class:`ServerGoneError` instead of
    blocking forever (meshcat's own socket waits indefinitely).
    """
    meshcat = require_meshcat()
    zmq_url = target.zmq_url if isinstance(target, MeshcatServer) else str(target)
    if _ask_url(zmq_url, timeout_ms=ZMQ_TIMEOUT_MS) is None:
        raise ServerGoneError(f"no meshcat server answers on {zmq_url}")
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL on connect
        vis = meshcat.Visualizer(zmq_url=zmq_url)
    _arm_timeouts(vis)
    return vis


def _arm_timeouts(vis) -> None:
    import zmq

    window = vis.window
    original_connect = window.connect_zmq

    def connect_with_timeouts() -> None:
        original_connect()
        for opt, value in ((zmq.LINGER, 0), (zmq.RCVTIMEO, ZMQ_TIMEOUT_MS),
                           (zmq.SNDTIMEO, ZMQ_TIMEOUT_MS)):
            window.zmq_socket.setsockopt(opt, value)

    window.connect_zmq = connect_with_timeouts
    connect_with_timeouts()


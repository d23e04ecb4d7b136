"""The managed meshcat server and live replays, checked in headless Chromium."""

from __future__ import annotations

import socket
import sys
import threading
import time

import numpy as np
import psutil
import pytest

from robots.viz import (
    MeshcatNotInstalledError,
    PortInUseError,
    ServerGoneError,
    browser,
    replay,
    server,
    start_server,
)
from scenarios.viz_demo import demo_logs

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def meshcat_server(tmp_path_factory):
    log = tmp_path_factory.mktemp("meshcat") / "server.log"
    srv = start_server(port=None, zmq_port=None, log_path=log)
    yield srv
    srv.stop()


def _listening(pid: int) -> list[tuple[str, int]]:
    conns = psutil.Process(pid).net_connections(kind="inet")
    return [(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN]


def test_server_listens_on_loopback_only(meshcat_server):
    listening = _listening(meshcat_server.pid)
    ports = {port for _, port in listening}
    assert meshcat_server.web_port in ports
    assert int(meshcat_server.zmq_url.rsplit(":", 1)[1]) in ports
    assert {ip for ip, _ in listening} == {"127.0.0.1"}, listening
    assert meshcat_server.web_url.startswith("http://127.0.0.1:")
    assert meshcat_server.log_path.exists()


def test_reuse_finds_the_running_server(meshcat_server):
    zmq_port = int(meshcat_server.zmq_url.rsplit(":", 1)[1])
    again = start_server(zmq_port=zmq_port, reuse=True)
    assert not again.owned and again.web_url == meshcat_server.web_url
    again.stop()  # not ours: leaves it running
    assert meshcat_server.alive()


def _free_port() -> socket.socket:
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    return sock


def test_port_taken_is_one_clear_error(tmp_path):
    with _free_port() as taken:
        port = taken.getsockname()[1]
        with pytest.raises(PortInUseError, match=f"web port {port} is already in use"):
            start_server(port=port, zmq_port=None, log_path=tmp_path / "a.log")
        with pytest.raises(PortInUseError, match=f"zmq port {port} is already in use"):
            start_server(port=None, zmq_port=port, log_path=tmp_path / "b.log")


def test_no_meshcat_is_one_clear_error(monkeypatch, tmp_path):
    for name in [m for m in sys.modules if m == "meshcat" or m.startswith("meshcat.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "meshcat", None)
    from robots.viz import export_html

    with pytest.raises(MeshcatNotInstalledError, match="pip install meshcat"):
        start_server()
    with pytest.raises(MeshcatNotInstalledError):
        export_html(demo_logs(duration=0.05), tmp_path / "x.html")


def test_stopped_server_raises_server_gone(tmp_path, monkeypatch):
    monkeypatch.setattr(server, "ZMQ_TIMEOUT_MS", 300)
    srv = start_server(port=None, zmq_port=None, log_path=tmp_path / "s.log")
    vis = srv.visualizer()
    srv.stop()
    assert not psutil.pid_exists(srv.pid or -1) or srv.process is None
    with pytest.raises(ServerGoneError):
        replay(demo_logs(duration=0.2), viewer=vis)


def _base_x(tab) -> float | None:
    return tab.evaluate("""() => {
        const n = viewer.scene_tree.find(["meshcat", "l1wbc", "pd", "robot", "base"]);
        return n && n.object.children.length ? n.object.position.x : null; }""")


def _wait(predicate, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError("condition not reached")
        time.sleep(0.05)


@pytest.mark.skipif(browser.missing() is not None, reason=str(browser.missing()))
def test_live_replay_moves_the_robot(meshcat_server):
    # a slow ramp (the base moves 0.2 m over 12 s) and a long run: a browser on a loaded
    # machine (the suite runs on two workers beside it) that draws seconds late still sees
    # the robot move by 6 cm between two looks; the replay is stopped after them
    logs = demo_logs(duration=16.0, ramp=(1.0, 13.0))
    stop = threading.Event()
    with browser.page(meshcat_server.web_url) as tab:
        tab.wait_for_function("typeof viewer !== 'undefined' && viewer.connection"
                              " && viewer.connection.readyState === 1", timeout=15000)
        errors: list[BaseException] = []

        def run() -> None:
            try:
                replay(logs, viewer=meshcat_server, realtime=True, stop=stop)
            except BaseException as err:  # reported below
                errors.append(err)

        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        _wait(lambda: (_base_x(tab) or 0.0) > 0.02, timeout=30)  # the ramp has begun
        first_x, first = _base_x(tab), tab.screenshot()
        _wait(lambda: _base_x(tab) - first_x > 0.06, timeout=30)
        second_x, second = _base_x(tab), tab.screenshot()
        assert thread.is_alive(), "the replay should still be running mid-run"
        stop.set()
        thread.join(timeout=20)
        assert not thread.is_alive(), "the replay should end when stopped"
        assert not errors, errors
    assert second_x > first_x
    a, b = browser.color_mask(first, "C0"), browser.color_mask(second, "C0")
    assert a.sum() > 1000 and b.sum() > 1000
    moved = np.logical_xor(a, b).sum()
    assert moved > 300, moved  # the robot's pixels are not where they were


def test_show_one_configuration(meshcat_server):
    from robots.planar_arm import PlanarArmParams, planar_arm
    from robots.viz import show

    vis = show(PlanarArmParams(object_mass=10.0), [0.1, 0.4], viewer=meshcat_server)
    show(planar_arm(), np.array([0.0, 0.2]), viewer=vis, color="C2", name="other")


def test_explicit_host_exposes_the_server(tmp_path):
    with start_server(host="0.0.0.0", port=None, zmq_port=None,
                      log_path=tmp_path / "h.log") as srv:
        listening = dict((port, ip) for ip, port in _listening(srv.pid))
        assert listening[srv.web_port] == "0.0.0.0"
        assert listening[int(srv.zmq_url.rsplit(":", 1)[1])] == "127.0.0.1"
    assert srv.process is None

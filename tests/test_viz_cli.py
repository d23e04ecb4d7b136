"""``l1wbc run --html`` and ``--viz`` on a real paper scenario, checked in headless Chromium."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from robots.viz import browser
from scenarios.cli import main

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
needs_browser = pytest.mark.skipif(browser.missing() is not None, reason=str(browser.missing()))


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _base_x(tab, lane: str) -> float | None:
    return tab.evaluate(f"""() => {{
        const n = viewer.scene_tree.find(["meshcat", "l1wbc", "{lane}", "robot", "base"]);
        return n && n.object.children.length ? n.object.position.x : null; }}""")


@needs_browser
def test_html_replay_of_paper_fig5_draws_both_robots(tmp_path):
    html = tmp_path / "fig5.html"
    code = main(["run", "paper-fig5", "--controller", "pd", "--controller", "l1pd", "--out",
                 str(tmp_path / "out"), "--html", str(html), "--set", "duration=4.0"])
    assert code == 0 and html.stat().st_size < 5e6
    with browser.page(html.as_uri()) as tab:
        browser.wait_for_scene(tab, "l1wbc/l1pd/robot/arm_link")
        names = set(browser.scene_names(tab))
        for name in ("pd", "l1pd", "robot", "base", "arm_link", "object", "force", "trace"):
            assert name in names, name
        tab.evaluate("() => { viewer.animator.pause(); viewer.animator.seek(3.5); }")
        tab.wait_for_timeout(300)
        png = tab.screenshot()
    assert browser.color_mask(png, "C0").sum() > 1500  # pd, blue
    assert browser.color_mask(png, "C1").sum() > 1500  # l1pd, orange


@needs_browser
def test_live_viz_streams_a_moving_robot_on_loopback(tmp_path):
    port = _free_port()
    out = tmp_path / "live"
    # stderr goes to a file and stdout is drained after the URL line: an undrained pipe
    # that fills up would block the viewer on a write and fake a hang on exit
    with open(tmp_path / "stderr.txt", "w") as stderr:
        proc = subprocess.Popen(
            [sys.executable, "-m", "scenarios", "run", "paper-fig4", "--controller", "pd",
             "--viz", "--realtime", "--viz-port", str(port), "--out", str(out),
             "--set", "duration=4.0"],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=stderr, stdin=subprocess.DEVNULL,
            text=True)
    try:
        url = None
        for line in proc.stdout:
            if line.startswith("meshcat viewer: "):
                url = line.split()[2]
                break
        threading.Thread(target=proc.stdout.read, daemon=True).start()
        assert url is not None and url.startswith("http://127.0.0.1:")
        # Results are on disk before the viewer starts.
        assert json.loads((out / "metrics.json").read_text())["pd"]["status"] == "ok"
        with browser.page(url) as tab:
            tab.wait_for_function("typeof viewer !== 'undefined'", timeout=15000)
            deadline = time.monotonic() + 30
            while (_base_x(tab, "pd") or 0.0) > 0.01:  # wait for (the next loop's) start
                assert time.monotonic() < deadline, "the replay never (re)started"
                time.sleep(0.05)
            while (_base_x(tab, "pd") or 0.0) < 0.02:  # the ramp starts at t = 1 s
                assert time.monotonic() < deadline, "the robot never moved"
                time.sleep(0.05)
            first_x, first = _base_x(tab, "pd"), tab.screenshot()
            while _base_x(tab, "pd") - first_x < 0.06:
                assert time.monotonic() < deadline, "the robot stopped moving"
                time.sleep(0.05)
            second = tab.screenshot()
        moved = np.logical_xor(browser.color_mask(first, "C0"), browser.color_mask(second, "C0"))
        assert moved.sum() > 300
        assert proc.poll() is None  # the viewer stays up until the user stops it
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            raise AssertionError("the viewer did not stop within 60 s of SIGINT; its stderr: "
                                 + (tmp_path / "stderr.txt").read_text()[-2000:]) from None
        assert code == 0
    finally:
        proc.kill()
        proc.wait()


def test_viewer_failure_keeps_the_results(tmp_path):
    # a taken port or a foreign host is bad input before the run (tests/test_hardening_inputs.py);
    # a viewer that fails after the run -- here a meshcat that does not import -- keeps
    # what the run wrote and says so, exit 3
    broken = tmp_path / "broken"
    (broken / "meshcat").mkdir(parents=True)
    (broken / "meshcat" / "__init__.py").write_text('raise ImportError("meshcat is broken")')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(broken), *filter(None, [os.environ.get("PYTHONPATH")])]))
    out = tmp_path / "out"
    result = subprocess.run(
        [sys.executable, "-m", "scenarios", "run", "paper-fig4", "--controller", "pd",
         "--viz", "--viz-port", str(_free_port()), "--out", str(out), "--set", "duration=1.0"],
        cwd=ROOT, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
        env=env)
    assert result.returncode == 3, result.stderr
    assert "visualization failed" in result.stderr and "Traceback" not in result.stderr
    assert "meshcat is broken" in result.stderr
    assert (out / "pd.npz").exists() and (out / "metrics.json").exists()


@needs_browser
def test_a_browser_that_disconnects_does_not_stop_the_replay(tmp_path):
    from robots.viz import replay, start_server
    from scenarios.viz_demo import demo_logs

    logs = demo_logs(duration=2.0)
    with start_server(port=None, zmq_port=None, log_path=tmp_path / "s.log") as server:
        for _ in range(3):  # several disconnects: the stock server's pipe would fill up
            with browser.page(server.web_url) as tab:
                tab.wait_for_function("typeof viewer !== 'undefined'", timeout=15000)
        started = time.monotonic()
        replay(logs, viewer=server, realtime=False)  # completes, nobody watching
        assert time.monotonic() - started < 30
        assert server.alive()


def test_sigint_stops_the_live_viewer_even_if_started_with_sigint_ignored(tmp_path):
    """A job started with ``&`` from a script inherits SIGINT ignored; the viewer must still
    stop on SIGINT (it installs the handler itself)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "scenarios", "run", "paper-fig4", "--controller", "pd",
         "--viz", "--viz-port", str(_free_port()), "--out", str(tmp_path / "ign"),
         "--set", "duration=1.0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
        text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        assert any(line.startswith("meshcat viewer: ") for line in proc.stdout)
        threading.Thread(target=proc.stdout.read, daemon=True).start()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        proc.kill()
        proc.wait()

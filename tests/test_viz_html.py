"""The exported HTML replay: self-contained, small, and drawn by a real (headless) browser."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robots.viz import browser
from scenarios.viz_demo import demo_logs

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def logs():
    return demo_logs(duration=3.0, push_amplitude=5.0, push_frequency=1.0)


def test_simulation_imports_no_meshcat():
    code = ("import sys, robots, robots.plant, scenarios.log, robots.viz; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('meshcat', 'zmq', 'IPython')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT,
                   env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


def test_html_is_self_contained_and_small(tmp_path, logs):
    from robots.viz import export_html

    path = export_html(logs, tmp_path / "run.html")
    text = path.read_text()
    assert path.stat().st_size < 5e6
    assert "MeshCat.Viewer" in text and "http://" not in text.split("<script>")[0]
    assert "<script src" not in text  # every script is inline


@pytest.mark.skipif(browser.missing() is not None, reason=str(browser.missing()))
def test_browser_draws_the_robots(tmp_path, logs):
    from robots.viz import export_html

    path = export_html(logs, tmp_path / "run.html")
    outside: list[str] = []
    with browser.page("about:blank") as tab:
        tab.route("**/*", lambda route: (outside.append(route.request.url), route.abort())
                  if not route.request.url.startswith(("file:", "data:", "about:"))
                  else route.continue_())
        tab.goto(path.as_uri())
        count = browser.wait_for_scene(tab, "l1wbc/pd_gcomp/robot/arm_link")
        assert count > 100
        assert tab.evaluate("window.l1wbc_ready") is True
        names = set(browser.scene_names(tab))
        for name in ("l1wbc", "pd", "pd_gcomp", "robot", "base", "arm_link", "block", "rod",
                     "object", "rail", "command", "target", "trace", "force", "push"):
            assert name in names, name
        tab.evaluate("() => { viewer.animator.pause(); viewer.animator.seek(2.5); }")
        tab.wait_for_timeout(300)
        png = tab.screenshot()
        (tmp_path / "run.png").write_bytes(png)
    assert outside == []  # the page asked for nothing over the network
    blue = browser.color_mask(png, "C0")
    orange = browser.color_mask(png, "C1")
    assert blue.sum() > 1500, blue.sum()
    assert orange.sum() > 1500, orange.sum()
    ys, xs = np.nonzero(blue)  # the robot is in the picture, not a sliver at an edge
    assert 0.15 < xs.mean() / blue.shape[1] < 0.85 and 0.15 < ys.mean() / blue.shape[0] < 0.85

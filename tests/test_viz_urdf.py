"""The viewer on the robots from URDF: ``l1wbc run --html/--viz`` on z1-rail and B1 + Z1.

The CLI runs as the installed console script, in a subprocess, from a temporary folder.
Decimated meshes are cached under ``~/.cache/l1wbc/meshes`` (robots.viz.meshes): a cold
cache adds about 15 s to the first B1 + Z1 export.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robots.viz import browser
from robots.viz.meshes import MIN_TRIANGLES, _cluster, decimate

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
needs_browser = pytest.mark.skipif(browser.missing() is not None, reason=str(browser.missing()))
HTML_LIMIT = 10e6
"""A 10 s replay of two controllers must stay below this [bytes]."""


def _cli() -> str:
    exe = Path(sys.executable).with_name("l1wbc")
    found = str(exe) if exe.exists() else shutil.which("l1wbc")
    if found is None:
        pytest.skip("the l1wbc console script is not installed")
    return found


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _run(tmp: Path, scenario: str, *extra: str) -> tuple[Path, subprocess.CompletedProcess]:
    html = tmp / f"{scenario}.html"
    result = subprocess.run(
        [_cli(), "run", scenario, "--set", "duration=1.0", "--out", str(tmp / scenario),
         "--html", str(html), *extra],
        cwd=tmp, capture_output=True, text=True, timeout=240, stdin=subprocess.DEVNULL)
    log = result.stdout[-2000:] + result.stderr[-2000:]
    # exit 1 only flags notes on the metrics of so short a run (e.g. no steady-state
    # window); a viewer failure is reported on stderr (and is exit 3 otherwise)
    assert result.returncode in (0, 1), log
    assert "visualization failed" not in result.stderr, log
    assert f"wrote {html}" in result.stdout and html.is_file(), log
    return html, result


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """The HTML replays of 1 s z1-rail-reach and b1z1-reach runs (b1z1 also live)."""
    tmp = tmp_path_factory.mktemp("urdf-viz")
    z1, _ = _run(tmp, "z1-rail-reach")
    b1, live = _run(tmp, "b1z1-reach", "--viz", "--viz-once", "--viz-port", str(_free_port()))
    return {"z1-rail-reach": z1, "b1z1-reach": b1, "live": live}


def _commands(html: Path) -> list[bytes]:
    text = html.read_text()
    blobs = json.loads(re.search(r"var blobs = (\[.*?\]);", text, re.S).group(1))
    return [base64.b64decode(b) for b in blobs]


def _ten_second_size(html: Path, duration: float = 1.0) -> float:
    """Size [bytes] of the same replay ``10 / duration`` times longer: the animation (and
    the traced path) grow with the run, everything else (script, meshes) does not."""
    import umsgpack

    total = html.stat().st_size
    growing = 0.0
    for raw in _commands(html):
        data = umsgpack.unpackb(raw)
        if data["type"] == "set_animation" or "/trace/" in data.get("path", ""):
            growing += len(raw) * 4 / 3  # base64
    return total + growing * (10.0 / duration - 1.0)


@pytest.mark.parametrize("scenario", ["z1-rail-reach", "b1z1-reach"])
def test_html_export_of_a_urdf_robot_is_small(exports, scenario):
    import umsgpack

    html = exports[scenario]
    paths = [umsgpack.unpackb(c).get("path", "") for c in _commands(html)]
    meshes = [p for p in paths if "/robot/" in p and p.count("/") >= 5]
    assert len(meshes) >= 8, paths[:20]  # one per visual geometry and lane
    assert html.stat().st_size < HTML_LIMIT
    estimate = _ten_second_size(html)
    print(f"{scenario}: 1 s {html.stat().st_size / 1e6:.2f} MB, 10 s ~{estimate / 1e6:.2f} MB")
    assert estimate < HTML_LIMIT


def test_quadruped_scene_has_ground_and_contacts(exports):
    import umsgpack

    paths = {umsgpack.unpackb(c).get("path", "") for c in _commands(exports["b1z1-reach"])}
    assert "/meshcat/l1wbc/ground" in paths
    for lane in ("pd", "l1pd"):
        for foot in ("FL_foot", "FR_foot", "RL_foot", "RR_foot"):
            assert f"/meshcat/l1wbc/{lane}/contacts/{foot}/on" in paths
    assert "meshcat viewer: http://127.0.0.1:" in exports["live"].stdout


def test_decimation_bounds_the_triangles():
    u, v = np.meshgrid(np.linspace(0, np.pi, 60), np.linspace(0, 2 * np.pi, 120))
    pts = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], -1).reshape(-1, 3)
    idx = np.arange(60 * 120).reshape(120, 60)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                            np.stack([a, d, c], -1).reshape(-1, 3)])
    mesh = decimate(pts, faces, 0.05)
    assert mesh.faces.dtype == np.uint32 and mesh.vertices.dtype == np.float32
    assert MIN_TRIANGLES <= len(mesh.faces) <= 0.08 * len(faces)
    v2, f2 = _cluster(pts.astype(np.float32), faces, 700)  # the fallback without the package
    assert 100 < len(f2) <= 700 and f2.max() < len(v2)


@needs_browser
def test_browser_draws_the_b1z1(exports, tmp_path):
    html = exports["b1z1-reach"]
    with browser.page(html.as_uri(), width=800, height=500) as tab:
        browser.wait_for_scene(tab, "l1wbc/l1pd/robot/root_joint")
        names = set(browser.scene_names(tab))
        for name in ("trunk_0", "link06_0", "gripperStator_0", "FL_calf_0", "ground",
                     "contacts", "command", "trace", "force"):
            assert name in names, name
        tab.evaluate("() => { viewer.animator.pause(); viewer.animator.seek(0.9); }")
        tab.wait_for_timeout(300)
        png = tab.screenshot()
        tab.evaluate("""() => viewer.handle_command({type: "set_property", path: "/meshcat/l1wbc",
                                                      property: "visible", value: false})""")
        tab.wait_for_timeout(300)
        empty = tab.screenshot()  # the same camera and background without the scene
    (tmp_path / "b1z1.png").write_bytes(png)
    for color in ("C0", "C1"):
        mask, base = browser.color_mask(png, color), browser.color_mask(empty, color)
        robot = mask & ~base  # the legend's swatch is in both
        assert base.sum() <= 150 and robot.sum() > 3000, (color, mask.sum(), base.sum())
        ys, xs = np.nonzero(robot)
        assert 0.1 < xs.mean() / mask.shape[1] < 0.9 and 0.1 < ys.mean() / mask.shape[0] < 0.9

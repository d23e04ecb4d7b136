"""Headless Chromium for screenshots and browser tests (Playwright, Debian's chromium).

Playwright's Python package drives the system browser (``/usr/lib/chromium/chromium``,
or ``$L1WBC_CHROMIUM``); it never downloads one. WebGL runs on SwiftShader.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

CHROMIUM_CANDIDATES = ("/usr/lib/chromium/chromium", "/usr/bin/chromium",
                       "/usr/bin/chromium-browser")
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run")


def chromium_path() -> str | None:
    """The Chromium executable to use, or None if none is installed."""
    env = os.environ.get("L1WBC_CHROMIUM")
    if env:
        return env if Path(env).exists() else None
    return next((p for p in CHROMIUM_CANDIDATES if Path(p).exists()), None)


def missing() -> str | None:
    """Why the browser cannot run here (None when it can)."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install playwright; no browser download)"
    if chromium_path() is None:
        return "chromium is not installed (apt-get install -y chromium)"
    return None


@contextlib.contextmanager
def page(url: str, width: int = 800, height: int = 600) -> Iterator:
    """A Playwright page showing ``url`` in a fresh headless Chromium profile."""
    from playwright.sync_api import sync_playwright

    reason = missing()
    if reason:
        raise RuntimeError(reason)
    profile = tempfile.mkdtemp(prefix="l1wbc-chromium-")
    try:
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                profile, executable_path=chromium_path(), headless=True,
                args=list(CHROMIUM_FLAGS), viewport={"width": width, "height": height})
            try:
                tab = context.pages[0] if context.pages else context.new_page()
                tab.goto(url)
                yield tab
            finally:
                context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def wait_for_scene(tab, expected: str | None = None, timeout: float = 20.0,
                   settle: float = 0.5) -> int:
    """Wait until ``viewer.num_messages_received`` stops changing; returns that count.

    ``expected`` (a scene-tree path like ``"l1wbc/pd/robot/base"``) must exist too.
    """
    deadline = time.monotonic() + timeout
    tab.wait_for_function("typeof viewer !== 'undefined'", timeout=timeout * 1000)
    last, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        count = tab.evaluate("viewer.num_messages_received")
        ready = expected is None or has_node(tab, expected)
        if count != last:
            last, since = count, time.monotonic()
        elif ready and count > 0 and time.monotonic() - since >= settle:
            return count
        time.sleep(0.1)
    raise TimeoutError(f"the scene did not settle within {timeout} s "
                       f"({last} messages, {expected!r} present: {has_node(tab, expected)})")


def has_node(tab, path: str | None) -> bool:
    """Whether ``/meshcat/<path>`` is in the page's scene tree."""
    if path is None:
        return True
    return bool(tab.evaluate("""(path) => {
        let node = viewer.scene_tree.find(["meshcat"].concat(path.split("/")));
        return node !== undefined && node.object !== undefined && node.object.children.length > 0;
    }""", path))


def scene_names(tab) -> list[str]:
    """Names of every three.js object in the page's scene."""
    return tab.evaluate("""() => { const names = [];
        viewer.scene.traverse(o => { if (o.name) names.push(o.name); }); return names; }""")


def color_mask(png: bytes, color: str | int, hue_tol: int = 10, min_sat: int = 100) -> np.ndarray:
    """Boolean mask of the pixels of a PNG whose hue is ``color``'s (any brightness).

    Shading changes brightness, not hue, so this finds a lit object of one colour against
    meshcat's grey background and grid. Hue and saturation are on PIL's 0..255 scale.
    """
    import io

    from PIL import Image

    from robots.viz.scene import color_int

    c = color_int(color)
    ref = Image.new("RGB", (1, 1), ((c >> 16) & 255, (c >> 8) & 255, c & 255)).convert("HSV")
    hue = int(np.asarray(ref)[0, 0, 0])
    hsv = np.asarray(Image.open(io.BytesIO(png)).convert("RGB").convert("HSV")).astype(int)
    dh = np.abs(hsv[..., 0] - hue)
    dh = np.minimum(dh, 256 - dh)
    return (dh <= hue_tol) & (hsv[..., 1] >= min_sat) & (hsv[..., 2] >= 40)


def screenshot(html: str | Path, png: str | Path, at: float | None = None, width: int = 800,
               height: int = 600, expected: str | None = None) -> Path:
    """Render an exported HTML replay in headless Chromium and save a PNG.

    Args:
        html: the file written by :func:`robots.viz.export_html`.
        png: where to write the screenshot.
        at: simulated time [s] to show (the animation is paused there); None: as loaded.
        width, height: viewport size [px].
        expected: scene-tree path to wait for (default: any command applied).
    """
    png = Path(png)
    with page(Path(html).resolve().as_uri(), width=width, height=height) as tab:
        wait_for_scene(tab, expected)
        tab.evaluate("() => { const c = document.querySelector('.dg.main');"
                     " if (c) c.style.display = 'none'; }")
        if at is not None:
            tab.evaluate(f"() => {{ viewer.animator.pause(); viewer.animator.seek({float(at)}); }}")
            tab.wait_for_timeout(300)
        png.write_bytes(tab.screenshot())
    return png

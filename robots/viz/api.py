"""show / replay / export_html: the viewer's public entry points.

Nothing here runs a simulation: every function only reads RunLogs (or a configuration),
so a viewer failure can never change or lose a result.

Frame rates: ``replay`` and ``export_html`` draw ``fps`` frames per simulated second
(default ``DEFAULT_FPS`` = 30), never every 1 ms control step. With ``realtime=True``
``replay`` paces those frames at wall-clock speed; otherwise it sends them as fast as the
server accepts them.
"""

from __future__ import annotations

import base64
import html
import json
import os
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from robots.planar_arm import PlanarArmParams
from robots.robot import Robot
from robots.viz.drawable import Drawable, drawable_for
from robots.viz.errors import ServerGoneError, require_meshcat
from robots.viz.scene import Scene, color_int
from robots.viz.server import MeshcatServer, connect, start_server

if TYPE_CHECKING:
    from meshcat.animation import Animation
    from meshcat.visualizer import Visualizer

    from scenarios.log import RunLog  # read only (any object with its attributes works)

DEFAULT_FPS = 30.0
"""Frames per simulated second of replays and exported animations [1/s]."""
KEY_TOLERANCE = 1e-5
"""Animation keys whose value stays within this of the last kept key (and whose successor
does too) are dropped: linear interpolation between kept keys redraws them within it
[m for positions, unit quaternion components, scale factors]."""


def _viewer(viewer: Visualizer | MeshcatServer | str | None) -> Visualizer:
    """A Visualizer: ``viewer`` itself, one on a server / zmq URL, or a reused/new server.

    With None, a server already answering on 127.0.0.1:6000 is reused; otherwise one is
    started on 127.0.0.1:7000 and left running after the call (so the browser tab stays
    live and the next call reuses it). Callers that want a server's lifetime bounded pass
    their own :class:`~robots.viz.server.MeshcatServer`.
    """
    if viewer is None:
        return connect(start_server(reuse=True))
    if hasattr(viewer, "window") and hasattr(viewer, "set_object"):
        return viewer
    return connect(viewer)


def show(robot: PlanarArmParams | Robot | dict[str, Any] | Drawable, q: ArrayLike,
         viewer: Visualizer | MeshcatServer | str | None = None, color: str | int = "C0",
         name: str = "robot") -> Visualizer:
    """Draw one configuration ``q`` of ``robot`` and return the Visualizer.

    Args:
        robot: PlanarArmParams, a planar-arm ``Robot``, a scenario dict (a URDF robot's
            too) or a Drawable (e.g. a :class:`~robots.viz.UrdfDrawable`).
        q: generalized position (planar arm: [x_b, theta] in m, rad; URDF: the model's q).
        viewer: a Visualizer, a MeshcatServer, a zmq URL, or None (reuse/start a server).
        color: ``"C0"``.. ``"C9"``, ``"#rrggbb"`` or 0xRRGGBB.
        name: scene-tree name under ``l1wbc/``.
    """
    require_meshcat()
    import meshcat.geometry as g

    from robots.viz.scene import ROOT, _geometry, _material

    vis = _viewer(viewer)
    drawable = drawable_for(robot)
    node = vis[f"{ROOT}/{name}"]
    try:
        node.delete()
        for shape in drawable.shapes:
            sv = node[f"robot/{shape.link}/{shape.name}"]
            sv.set_object(_geometry(g, shape), _material(g, shape, color_int(color)))
            sv.set_transform(shape.offset)
        for link, pose in drawable.placements(np.asarray(q, dtype=float)).items():
            node[f"robot/{link}"].set_transform(pose)
    except _zmq_again() as err:
        raise ServerGoneError("the meshcat server stopped answering") from err
    return vis


def replay(logs: RunLog | Sequence[RunLog],
           viewer: Visualizer | MeshcatServer | str | None = None, realtime: bool = False,
           fps: float = DEFAULT_FPS, layout: str = "offset",
           stop: threading.Event | None = None) -> Visualizer:
    """Stream rollouts into a live viewer; returns the Visualizer.

    Args:
        logs: a RunLog or a list of them (one colour-coded robot per log).
        viewer: a Visualizer, a MeshcatServer, a zmq URL, or None (reuse/start a server).
        realtime: pace frames at wall-clock speed (1 simulated s per s).
        fps: frames per simulated second [1/s].
        layout: ``"offset"`` (lanes side by side along y) or ``"overlay"``.
        stop: set this event to end the replay early.

    Raises:
        ServerGoneError: the server stopped answering (the logs are untouched).
    """
    require_meshcat()
    logs = logs if isinstance(logs, list | tuple) else [logs]
    scene = Scene(logs, fps=fps, layout=layout)
    vis = _viewer(viewer)
    reveals = sorted([(path, j, True) for path, j in scene.trace_reveals()]
                     + [t for t in scene.toggles() if t[1] > 0], key=lambda item: item[1])
    try:
        scene.setup(vis)
        start, shown = time.monotonic(), 0
        for j in range(len(scene.times)):
            if stop is not None and stop.is_set():
                break
            if realtime:
                delay = start + (scene.times[j] - scene.times[0]) - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            for path, pose in scene.poses(j).items():
                vis[path].set_transform(pose)
            while shown < len(reveals) and reveals[shown][1] <= j:
                path, _, visible = reveals[shown]
                vis[path].set_property("visible", visible)
                shown += 1
    except _zmq_again() as err:
        raise ServerGoneError("the meshcat server stopped answering during the replay; the "
                              "simulation result is unaffected") from err
    return vis


def animation_of(scene: Scene) -> Animation:
    """A ``meshcat.animation.Animation`` of ``scene`` at ``scene.fps``."""
    meshcat = require_meshcat()
    tf = meshcat.transformations
    anim = meshcat.animation.Animation(default_framerate=scene.fps)
    scaled = scene.scaled_paths()
    root = meshcat.visualizer.Visualizer.__new__(meshcat.visualizer.Visualizer)
    root.path = meshcat.path.Path(("meshcat",))
    for j in range(len(scene.times)):
        frame = anim.at_frame(root, j)
        for path, pose in scene.poses(j).items():
            node = frame[path]
            scale = np.linalg.norm(pose[:3, :3], axis=0)
            rot = np.eye(4)
            rot[:3, :3] = pose[:3, :3] / scale
            quat = tf.quaternion_from_matrix(rot)
            node.set_property("position", "vector3", [float(v) for v in pose[:3, 3]])
            node.set_property("quaternion", "quaternion",
                              [float(quat[1]), float(quat[2]), float(quat[3]), float(quat[0])])
            if path in scaled:
                node.set_property("scale", "vector3", [float(v) for v in scale])
    for path, first in scene.trace_reveals():
        node = anim.at_frame(root, 0)[path]
        node.set_property("visible", "boolean", False)
        anim.at_frame(root, first)[path].set_property("visible", "boolean", True)
    for path, j, visible in scene.toggles():
        anim.at_frame(root, j)[path].set_property("visible", "boolean", visible)
    for clip in anim.clips.values():
        for track in clip.tracks.values():
            if track.jstype in ("vector3", "quaternion"):
                _thin(track, KEY_TOLERANCE)
    return anim


def _thin(track, tol: float) -> None:
    """Drop the keys of ``track`` that interpolation between its neighbours redraws."""
    values = np.asarray(track.values, dtype=float)
    if len(values) < 3:
        return
    keep, last = [0], values[0]
    for j in range(1, len(values) - 1):
        if (np.max(np.abs(values[j] - last)) > tol
                or np.max(np.abs(values[j + 1] - last)) > tol):
            keep.append(j)
            last = values[j]
    keep.append(len(values) - 1)
    track.frames = [track.frames[j] for j in keep]
    track.values = [track.values[j] for j in keep]


def export_html(logs: RunLog | Sequence[RunLog], path: str | Path, fps: float = DEFAULT_FPS,
                layout: str = "offset", play: bool = True) -> Path:
    """Write a self-contained HTML replay (opens offline) of the rollouts; returns its path.

    The file holds meshcat's viewer script and the scene's commands (objects, camera,
    one ``set_animation`` with ``fps`` keyframes per simulated second); no server, no
    network. The page's ``viewer.num_messages_received`` counts the applied commands and
    ``window.l1wbc_ready`` turns true once all of them are applied. The file is written
    through a temporary file next to it and a rename (never half-written).
    """
    meshcat = require_meshcat()
    logs = logs if isinstance(logs, list | tuple) else [logs]
    scene = Scene(logs, fps=fps, layout=layout)
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    scene.setup(vis)
    vis.set_animation(animation_of(scene), play=play, repetitions=1)
    path = Path(path)
    text = page(window.commands, scene.legend(), title=_title(logs))
    # through a temporary file and a rename: the page appears whole or not at all
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{threading.get_ident()}")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


class RecordingWindow:
    """Stands in for meshcat's ViewerWindow: keeps the encoded commands instead of sending.

    Like meshcat's server tree it keeps the latest object / transform / animation per path
    (all property changes are kept, in order).
    """

    def __init__(self) -> None:
        self._latest: dict[tuple[str, str], bytes] = {}
        self._order: list[tuple[str, str] | bytes] = []

    def send(self, command) -> None:
        import umsgpack

        data = command.lower()
        kind = data["type"]
        # keyframe values need no double precision: float32 keeps 0.1 um at 1 m
        packed = umsgpack.packb(data, force_float_precision="single"
                                if kind == "set_animation" else "double")
        if kind == "delete":
            gone = data["path"].rstrip("/") + "/"
            self._order = [k for k in self._order if isinstance(k, bytes)
                           or not (k[1] + "/").startswith(gone)]
            self._latest = {k: v for k, v in self._latest.items()
                            if not (k[1] + "/").startswith(gone)}
        elif kind in ("set_object", "set_transform", "set_animation"):
            key = (kind, data["path"])
            if key not in self._latest:
                self._order.append(key)
            self._latest[key] = packed
        else:
            self._order.append(packed)

    @property
    def commands(self) -> list[bytes]:
        """The msgpack-encoded commands, in the order the viewer must apply them."""
        return [k if isinstance(k, bytes) else self._latest[k] for k in self._order]

    def get_scene(self) -> str:
        """The self-contained HTML page (what ``Visualizer.static_html()`` returns)."""
        return page(self.commands, [])


def page(commands: list[bytes], legend: list[tuple[str, str]], title: str = "l1wbc") -> str:
    """An offline HTML page running meshcat's viewer on ``commands``."""
    meshcat = require_meshcat()
    js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
    blobs = json.dumps([base64.b64encode(c).decode("ascii") for c in commands])
    items = "".join(
        f'<span><i style="background:{c}"></i>{html.escape(n)}</span>' for n, c in legend)
    return _PAGE.format(title=html.escape(title), js=js.replace("</script", "<\\/script"),
                        blobs=blobs, legend=items)


def _title(logs) -> str:
    name = (logs[0].scenario or {}).get("name", "rollout") if logs else "rollout"
    return f"l1wbc: {name} ({', '.join(str(log.controller) for log in logs)})"


def _zmq_again():
    import zmq

    return zmq.error.Again


_PAGE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body{{margin:0}} #meshcat-pane{{width:100vw;height:100vh;overflow:hidden}}
#legend{{position:fixed;left:8px;bottom:8px;font:13px sans-serif;background:#fffc;
padding:4px 8px;border-radius:4px}} #legend span{{margin-right:10px}}
#legend i{{display:inline-block;width:10px;height:10px;margin-right:4px}}</style></head>
<body><div id="meshcat-pane"></div><div id="legend">{legend}</div>
<script>{js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var blobs = {blobs};
  for (var i = 0; i < blobs.length; i++) {{
    var bin = atob(blobs[i]), bytes = new Uint8Array(bin.length);
    for (var k = 0; k < bin.length; k++) bytes[k] = bin.charCodeAt(k);
    viewer.handle_command_message({{data: bytes.buffer}});
  }}
  window.l1wbc_ready = true;
}})();
</script></body></html>
"""

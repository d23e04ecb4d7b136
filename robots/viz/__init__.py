"""meshcat visualization of rollouts: live replays and self-contained HTML files.

Importing :mod:`robots` or running a simulation never imports this package; importing
it does not import meshcat either (that happens when a function needs it, and a missing
meshcat raises :class:`MeshcatNotInstalledError`).

    from robots.viz import start_server, replay, export_html
    with start_server() as server:          # 127.0.0.1 only; server.web_url to open
        replay(logs, server, realtime=True)
    export_html(logs, "run.html")

Robots from URDF (``robot.kind = "urdf"`` scenarios) are drawn with decimated visual
meshes (:mod:`robots.viz.meshes`, cached under ``~/.cache/l1wbc/meshes``).
"""

from robots.viz.api import DEFAULT_FPS, animation_of, export_html, replay, show
from robots.viz.drawable import Drawable, PlanarArmDrawable, drawable_for, params_from_plant
from robots.viz.errors import (
    MeshcatNotInstalledError,
    PortInUseError,
    ServerGoneError,
    ServerStartTimeout,
    VizError,
)
from robots.viz.scene import COLORS, FORCE_SCALE, PUSH_SCALE, Scene
from robots.viz.server import MeshcatServer, connect, start_server
from robots.viz.shapes import Shape
from robots.viz.urdf_drawable import UrdfDrawable

__all__ = [
    "COLORS",
    "DEFAULT_FPS",
    "FORCE_SCALE",
    "PUSH_SCALE",
    "Drawable",
    "MeshcatNotInstalledError",
    "MeshcatServer",
    "PlanarArmDrawable",
    "PortInUseError",
    "Scene",
    "ServerGoneError",
    "ServerStartTimeout",
    "Shape",
    "UrdfDrawable",
    "VizError",
    "animation_of",
    "connect",
    "drawable_for",
    "export_html",
    "params_from_plant",
    "replay",
    "show",
    "start_server",
]

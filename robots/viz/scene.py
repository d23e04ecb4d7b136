"""The scene of one or more rollouts: static objects and per-frame poses.

Scene tree (under meshcat's ``/meshcat``), one lane per RunLog::

    l1wbc/<controller>/robot/<link>/<shape>   the robot (controller colour)
    l1wbc/<controller>/rail                   the base's rail (grey; rail robots)
    l1wbc/<controller>/contacts/<frame>/{on,off}  contact markers (legged robots): dark
                                              while the foot touches, yellow while lifted
    l1wbc/ground                              the ground plane (legged robots; grey)
    l1wbc/<controller>/command                commanded EE path r(t), whole run (dark grey)
    l1wbc/<controller>/target                 commanded EE point r(t) now (dark grey sphere)
    l1wbc/<controller>/trace/<k>              traced EE path, chunk k (controller colour)
    l1wbc/<controller>/force/{shaft,head}     commanded task force u at the EE
    l1wbc/<controller>/push/{shaft,head}      external push on the base (dark grey)

Colours follow matplotlib's default cycle (C0 blue, C1 orange, ...) in the order of the
logs, as in the plots. Arrows are drawn ``FORCE_SCALE`` m per N (u) and ``PUSH_SCALE``
m per N (push). With ``layout="offset"`` lane i is shifted by ``i * spacing`` along y
(the camera looks along +y, so lane 0 is in front); ``"overlay"`` draws all at y = 0.
The default spacing is the drawable's ``lane_spacing`` (0.35 m for the planar arm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.viz.drawable import Drawable, drawable_for
from robots.viz.shapes import Shape, translation

FORCE_SCALE = 0.002
"""Commanded task force arrow length per force [m/N] (100 N -> 0.2 m)."""
PUSH_SCALE = 0.01
"""External push arrow length per force [m/N] (15 N -> 0.15 m)."""
TRACE_CHUNK = 0.1
"""Duration of one traced-path segment [s]; the trace grows by one segment at a time."""

COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
          "#7f7f7f", "#bcbd22", "#17becf")
"""matplotlib's default colour cycle C0..C9."""
NEUTRAL = 0x9a9a9a
DARK = 0x333333
GROUND = 0xd0d3d6
LIFTED = 0xffcc00
"""Colour of a contact marker whose foot is off the ground."""
CONTACT_RADIUS = 0.03
"""Radius of the contact markers [m]."""
SHAFT_RADIUS, HEAD_LENGTH, HEAD_RADIUS = 0.006, 0.03, 0.014
"""Arrow dimensions [m]."""
ROOT = "l1wbc"
ARROW_PARTS = ("shaft", "head")


def color_int(color: str | int) -> int:
    """0xRRGGBB from ``"#rrggbb"``, ``"C3"`` or an int."""
    if isinstance(color, int):
        return color
    if color.startswith("C") and color[1:].isdigit():
        color = COLORS[int(color[1:]) % len(COLORS)]
    return int(color.lstrip("#"), 16)


def shade(color: int, factor: float) -> int:
    """``color`` with every channel multiplied by ``factor`` (clipped)."""
    rgb = [(color >> s) & 0xFF for s in (16, 8, 0)]
    r, g, b = (min(255, int(c * factor)) for c in rgb)
    return (r << 16) | (g << 8) | b


def arrow_poses(origin: np.ndarray, vec: np.ndarray) -> dict[str, np.ndarray]:
    """Poses of an arrow node and its parts so that it spans origin -> origin + vec [m].

    The node's local y axis points along ``vec``; the shaft (a unit-height cylinder) is
    scaled to the length, the head (a cone) shrinks for arrows shorter than two heads.
    """
    length = float(np.linalg.norm(vec))
    d = vec / length if length > 1e-9 else np.array([1.0, 0.0, 0.0])
    a = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(d, a)
    x /= np.linalg.norm(x)
    node = translation(origin)
    node[:3, :3] = np.column_stack([x, d, np.cross(x, d)])
    head = min(HEAD_LENGTH, 0.5 * length)
    s = max(head / HEAD_LENGTH, 1e-6)
    shaft_len = max(length - head, 1e-6)
    shaft = translation([0.0, shaft_len / 2.0, 0.0]) @ np.diag([1.0, shaft_len, 1.0, 1.0])
    tip = translation([0.0, shaft_len + head / 2.0, 0.0]) @ np.diag([s, s, s, 1.0])
    return {"": node, "shaft": shaft, "head": tip}


def sample_indices(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index of the last log row at or before each of ``times`` (clamped to the log)."""
    idx = np.searchsorted(t, times + 1e-9, side="right") - 1
    return np.clip(idx, 0, len(t) - 1)


def _lift(vectors: np.ndarray, axes: tuple[int, ...]) -> np.ndarray:
    """(N, k) task vectors -> (N, 3) world vectors (zeros on untracked axes)."""
    out = np.zeros((len(vectors), 3))
    out[:, list(axes)] = np.asarray(vectors)[:, : len(axes)]
    return out


@dataclass
class Lane:
    """One controller's rollout as drawn.

    Attributes:
        name: scene-tree name (controller name, made unique).
        color: controller colour 0xRRGGBB.
        drawable: the robot's drawable description.
        offset: where the lane's origin sits in the world [m].
        rows: log row shown at each frame of the scene's time grid.
        q, ee, r, u, push: the log's arrays in world coordinates [m, rad, N].
        in_contact: (N, nc) contact flags of the log's contact frames (nc = 0: none).
    """

    name: str
    color: int
    drawable: Drawable
    offset: np.ndarray
    rows: np.ndarray
    q: np.ndarray
    ee: np.ndarray
    r: np.ndarray
    u: np.ndarray
    push: np.ndarray
    in_contact: np.ndarray

    @property
    def path(self) -> str:
        return f"{ROOT}/{self.name}"


class Scene:
    """Lanes on a common time grid of ``fps`` frames per simulated second.

    Args:
        logs: RunLogs (or anything with ``controller``, ``scenario`` and the arrays).
        fps: frames per simulated second [1/s].
        layout: ``"offset"`` or ``"overlay"`` (module docstring).
        spacing: lane spacing along y for ``"offset"`` [m] (None: the drawable's
            ``lane_spacing``, else 0.35).
        drawable: robot description to use instead of the one read from each scenario.
    """

    def __init__(self, logs, fps: float = 30.0, layout: str = "offset",
                 spacing: float | None = None,
                 drawable: Drawable | None = None) -> None:
        if not logs:
            raise ValueError("nothing to draw: no logs given")
        if layout not in ("offset", "overlay"):
            raise ValueError(f"layout must be 'offset' or 'overlay', got {layout!r}")
        if fps <= 0:
            raise ValueError(f"fps must be positive, got {fps!r}")
        self.fps = float(fps)
        t0 = min(float(log.t[0]) for log in logs)
        t1 = max(float(log.t[-1]) for log in logs)
        self.times = t0 + np.arange(int(np.floor((t1 - t0) * self.fps + 1e-9)) + 1) / self.fps
        self.lanes: list[Lane] = []
        seen: set[str] = set()
        for i, log in enumerate(logs):
            name = str(log.controller).replace("/", "_") or "run"
            while name in seen:
                name += "_"
            seen.add(name)
            meta = getattr(log, "meta", None) or {}
            robot = drawable or drawable_for(meta if "urdf_spec" in meta else log.scenario)
            axes = robot.task_axes
            rows = sample_indices(np.asarray(log.t), self.times)
            gap = spacing if spacing is not None else getattr(robot, "lane_spacing", 0.35)
            dy = i * gap if layout == "offset" else 0.0
            arrays = log.arrays
            push = arrays.get("push", np.zeros((len(log.t), 3)))
            nc = len(getattr(robot, "contact_frames", ()))
            contact = np.asarray(arrays.get("in_contact", np.ones((len(log.t), nc))), bool)
            self.lanes.append(Lane(
                name=name, color=color_int(f"C{i}"), drawable=robot,
                offset=np.array([0.0, dy, 0.0]), rows=rows, q=np.asarray(log.q),
                ee=np.asarray(arrays["ee"]) if "ee" in arrays else _lift(log.X[:, 0::2], axes),
                r=_lift(log.r, axes), u=_lift(log.u, axes), push=np.asarray(push),
                in_contact=contact.reshape(len(log.t), -1)[:, :nc]))
        self.ground = _ground_of(logs[0])
        """The shaped ground the runs walked on (None: flat, the plane z = 0)."""
        frames = max(1, int(round(TRACE_CHUNK * self.fps)))
        n = len(self.times)
        self.chunk_bounds = [(b, min(b + frames, n - 1)) for b in range(0, max(n - 1, 1), frames)]

    @property
    def duration(self) -> float:
        """Simulated time spanned by the frames [s]."""
        return float(self.times[-1] - self.times[0])

    def legend(self) -> list[tuple[str, str]]:
        """(controller, "#rrggbb") per lane."""
        return [(lane.name, f"#{lane.color:06x}") for lane in self.lanes]

    def setup(self, vis) -> None:
        """Send every static object, the camera and the first frame to ``vis``."""
        import meshcat.geometry as g

        vis[ROOT].delete()
        for lane in self.lanes:
            lv = vis[lane.path]
            lv.set_transform(translation(lane.offset))
            for shape in lane.drawable.shapes:
                node = lv[f"robot/{shape.link}/{shape.name}"]
                node.set_object(_geometry(g, shape), _material(g, shape, lane.color))
                node.set_transform(shape.offset)
            if getattr(lane.drawable, "scenery", "rail") == "rail":
                base_x = lane.q[:, 0]
                span = (float(base_x.min()) - 0.25, float(base_x.max()) + 0.45)
                rail = g.Box([span[1] - span[0], 0.04, 0.01])
                z = getattr(lane.drawable, "rail_z", -0.08) - 0.005
                lv["rail"].set_object(rail, g.MeshLambertMaterial(color=NEUTRAL))
                lv["rail"].set_transform(translation([(span[0] + span[1]) / 2.0, 0.0, z]))
            for name in getattr(lane.drawable, "contact_frames", ()):
                for state, color in (("on", DARK), ("off", LIFTED)):
                    lv[f"contacts/{name}/{state}"].set_object(
                        g.Sphere(CONTACT_RADIUS), g.MeshLambertMaterial(color=color))
            lv["command"].set_object(_line(g, lane.r[lane.rows], DARK))
            lv["target"].set_object(g.Sphere(0.01), g.MeshLambertMaterial(color=DARK))
            ee = lane.ee[lane.rows]
            for k, (b0, b1) in enumerate(self.chunk_bounds):
                chunk = lv[f"trace/{k}"]
                chunk.set_object(_line(g, ee[b0:b1 + 1], lane.color))
                chunk.set_property("visible", False)
            for arrow, color in (("force", lane.color), ("push", DARK)):
                mat = g.MeshLambertMaterial(color=shade(color, 0.8))
                lv[f"{arrow}/shaft"].set_object(g.Cylinder(1.0, SHAFT_RADIUS), mat)
                lv[f"{arrow}/head"].set_object(
                    g.Cylinder(HEAD_LENGTH, radiusTop=0.0, radiusBottom=HEAD_RADIUS), mat)
        self._ground(vis, g)
        self._camera(vis)
        for path, pose in self.poses(0).items():
            vis[path].set_transform(pose)
        for path, j, visible in self.toggles():
            if j == 0:
                vis[path].set_property("visible", visible)

    def _view_points(self) -> np.ndarray | None:
        """World points (lane offsets included) to frame, or None for the planar arm."""
        if not all(hasattr(lane.drawable, "view_points") for lane in self.lanes):
            return None
        pts = []
        for lane in self.lanes:
            for k in np.unique(lane.rows[np.linspace(0, len(lane.rows) - 1, 8).astype(int)]):
                pts.append(lane.drawable.view_points(lane.q[k]) + lane.offset)
            pts.append(lane.ee[lane.rows] + lane.offset)
        return np.vstack(pts)

    def _ground(self, vis, g) -> None:
        """A ground plane under every lane when some lane stands on the ground."""
        ground = [lane for lane in self.lanes if getattr(lane.drawable, "scenery", "") == "ground"]
        pts = self._view_points() if ground else None
        if pts is None:
            return
        lo, hi = pts.min(axis=0) - 0.6, pts.max(axis=0) + 0.6
        if self.ground is not None:  # a mesh of the shaped ground under each lane
            material = g.MeshLambertMaterial(color=GROUND)
            for lane in ground:
                dy = float(lane.offset[1])
                vertices, faces = terrain_mesh(self.ground, lo[0], hi[0], dy - 0.5 * lane_gap(
                    self, lane), dy + 0.5 * lane_gap(self, lane), dy)
                vis[f"{ROOT}/ground/{lane.name}"].set_object(
                    g.TriangularMeshGeometry(vertices, faces), material)
            return
        z = float(getattr(ground[0].drawable, "ground_z", 0.0))
        vis[f"{ROOT}/ground"].set_object(g.Box([hi[0] - lo[0], hi[1] - lo[1], 0.01]),
                                         g.MeshLambertMaterial(color=GROUND))
        vis[f"{ROOT}/ground"].set_transform(translation([(lo[0] + hi[0]) / 2.0,
                                                         (lo[1] + hi[1]) / 2.0, z - 0.0051]))

    def _camera(self, vis) -> None:
        pts = self._view_points()
        if pts is not None:
            self._frame(vis, pts)
            return
        x = np.concatenate([lane.ee[:, 0] for lane in self.lanes] +
                           [lane.q[:, 0] for lane in self.lanes])
        y_mid = float(np.mean([lane.offset[1] for lane in self.lanes]))
        target = np.array([0.5 * (x.min() + x.max()), y_mid, 0.08])
        spread = max(lane.offset[1] for lane in self.lanes) - min(lane.offset[1]
                                                                 for lane in self.lanes)
        reach = max(0.5, float(x.max() - x.min()) + 0.25, spread + 0.3)
        eye = np.array([0.15, -0.9, 0.2]) * reach  # camera position from the target [m]
        # meshcat's orbit controls look at the world origin: move the scene, not the camera
        vis[ROOT].set_transform(translation(-target))
        vis["/Grid"].set_transform(translation([0.0, 0.0, -0.095 - target[2]]))
        vis["/Axes"].set_property("visible", False)
        vis["/Background"].set_property("top_color", [1.0, 1.0, 1.0])
        vis["/Background"].set_property("bottom_color", [0.82, 0.84, 0.86])
        # the camera sits in the "rotated" frame (x, z, -y) of meshcat's y-up convention
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(eye[0]), float(eye[2]), float(-eye[1])])

    def _frame(self, vis, pts: np.ndarray) -> None:
        """Camera on the bounding box of ``pts`` (URDF robots), grid on the floor."""
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        target = 0.5 * (lo + hi)
        size = hi - lo
        reach = max(0.8, float(np.hypot(size[0], size[1])), 1.3 * size[2])
        eye = np.array([0.75, -1.0, 0.6]) * 0.75 * reach  # from the front left, above
        floor = min(float(getattr(lane.drawable, "floor_z", 0.0)) for lane in self.lanes)
        vis[ROOT].set_transform(translation(-target))
        vis["/Grid"].set_transform(translation([0.0, 0.0, floor + 0.001 - target[2]]))
        if self.ground is not None:  # the shaped ground's mesh is the floor: no flat grid
            vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Background"].set_property("top_color", [1.0, 1.0, 1.0])
        vis["/Background"].set_property("bottom_color", [0.82, 0.84, 0.86])
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(eye[0]), float(eye[2]), float(-eye[1])])

    def poses(self, j: int) -> dict[str, np.ndarray]:
        """Pose of every moving node (path -> 4x4, lane coordinates) at frame ``j``."""
        out: dict[str, np.ndarray] = {}
        for lane in self.lanes:
            k = lane.rows[j]
            for link, pose in lane.drawable.placements(lane.q[k]).items():
                out[f"{lane.path}/robot/{link}"] = pose
            out[f"{lane.path}/target"] = translation(lane.r[k])
            if lane.in_contact.shape[1]:
                feet = lane.drawable.contact_points(lane.q[k])
                for name, point in zip(lane.drawable.contact_frames, feet, strict=True):
                    out[f"{lane.path}/contacts/{name}"] = translation(point)
            base = lane.drawable.base_position(lane.q[k])
            push = lane.push[k] * PUSH_SCALE
            for arrow, origin, vec in (("force", lane.ee[k], lane.u[k] * FORCE_SCALE),
                                       ("push", base - push - np.array([0.09 * np.sign(
                                           push[0]), 0.0, 0.0]), push)):
                for part, pose in arrow_poses(origin, vec).items():
                    out[f"{lane.path}/{arrow}" + (f"/{part}" if part else "")] = pose
        return out

    def trace_reveals(self) -> list[tuple[str, int]]:
        """(trace chunk path, first frame it is visible) for every chunk of every lane."""
        return [(f"{lane.path}/trace/{k}", b1) for lane in self.lanes
                for k, (_, b1) in enumerate(self.chunk_bounds)]

    def toggles(self) -> list[tuple[str, int, bool]]:
        """(contact marker path, frame, visible) at frame 0 and wherever a foot's contact
        state changes, for every lane."""
        out = []
        for lane in self.lanes:
            flags = lane.in_contact[lane.rows]
            for c, name in enumerate(getattr(lane.drawable, "contact_frames", ())[
                    :flags.shape[1]]):
                col = flags[:, c]
                for j in [0] + list(np.flatnonzero(col[1:] != col[:-1]) + 1):
                    on = bool(col[j])
                    out.append((f"{lane.path}/contacts/{name}/on", int(j), on))
                    out.append((f"{lane.path}/contacts/{name}/off", int(j), not on))
        return out

    def scaled_paths(self) -> set[str]:
        """Paths whose poses carry a scale (animations need a scale track for these)."""
        return {f"{lane.path}/{a}/{p}" for lane in self.lanes for a in ("force", "push")
                for p in ARROW_PARTS}


def _geometry(g, shape: Shape):
    if shape.kind == "box":
        return g.Box(list(shape.size))
    if shape.kind == "cylinder":
        return g.Cylinder(shape.size[0], shape.size[1])
    if shape.kind == "sphere":
        return g.Sphere(shape.size[0])
    if shape.kind == "mesh" and shape.mesh is not None:
        return g.TriangularMeshGeometry(shape.mesh.vertices, shape.mesh.faces)
    raise ValueError(f"unknown shape kind {shape.kind!r}")


def _material(g, shape: Shape, color: int):
    tint = {"primary": color, "dark": shade(color, 0.6), "neutral": NEUTRAL}[shape.tint]
    return g.MeshLambertMaterial(color=tint)


def _line(g, points: np.ndarray, color: int):
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    return g.Line(g.PointsGeometry(pts.T), g.LineBasicMaterial(color=color))


TERRAIN_SPACING = 0.025
"""Grid spacing of the shaped ground's mesh in the viewer [m]."""


def _ground_of(log):
    """The :class:`~robots.terrain.Ground` of a log's ``[terrain]``, None when flat (or
    a log from before terrain)."""
    spec = (getattr(log, "scenario", None) or {}).get("terrain")
    if not isinstance(spec, dict) or spec.get("kind", "flat") == "flat":
        return None
    from robots.terrain import TerrainSpec, make_ground

    return make_ground(TerrainSpec(**spec))


def lane_gap(scene: Scene, lane: Lane) -> float:
    """The width [m] of ground drawn under a lane: the lanes' spacing, or 1.2 m alone."""
    offsets = sorted({float(other.offset[1]) for other in scene.lanes})
    gaps = [b - a for a, b in zip(offsets, offsets[1:], strict=False) if b > a]
    return min(gaps) if gaps else 1.2


def terrain_mesh(ground, x0: float, x1: float, y0: float, y1: float, dy: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3), triangles (m, 3)) of ``ground`` over [x0, x1] x [y0, y1] [m], for
    a lane drawn ``dy`` [m] to the side of where it ran (its ground moves with it)."""
    xs = np.linspace(x0, x1, max(2, int(np.ceil((x1 - x0) / TERRAIN_SPACING)) + 1))
    ys = np.linspace(y0, y1, max(2, int(np.ceil((y1 - y0) / TERRAIN_SPACING)) + 1))
    gx, gy = np.meshgrid(xs, ys)
    vertices = np.column_stack([gx.ravel(), gy.ravel(),
                                np.asarray(ground.height(gx, gy - dy)).ravel()])
    nx = len(xs)
    i, j = np.meshgrid(np.arange(len(ys) - 1), np.arange(nx - 1), indexing="ij")
    corner = (i * nx + j).ravel()
    faces = np.concatenate([np.column_stack([corner, corner + 1, corner + nx + 1]),
                            np.column_stack([corner, corner + nx + 1, corner + nx])])
    return vertices, faces

"""A URDF robot's visual geometry for the viewer: Pinocchio-loaded, decimated, cached.

:func:`visual_parts` loads the VISUAL geometry of a :class:`~robots.urdf.UrdfRobotSpec`
with ``pin.buildGeomFromUrdf`` (mesh ``package://`` paths resolve inside
example-robot-data's ``share`` folder), locks the spec's ``locked_joints`` at its keyframe
exactly as :func:`robots.urdf.build_urdf_robot` does (``pin.buildReducedModel``), and
decimates every mesh to about ``fraction`` of its triangles (the full B1 + Z1 visual
meshes have 1.0 M triangles: 121 MB in an HTML replay; 5 % of them look the same).

Decimation uses ``fast_simplification`` (quadric error) when it is installed, otherwise a
numpy vertex-clustering fallback (coarser looking, same size bound).

Caches: in memory per process, and on disk as one ``.npz`` per robot and fraction under
``$L1WBC_CACHE_DIR`` (default ``$XDG_CACHE_HOME/l1wbc`` or ``~/.cache/l1wbc``), in
``meshes/``. Loading B1 + Z1 from the URDF costs about 10 s; a cache hit about 20 ms.
The key hashes the URDF, SRDF and every mesh file's size and mtime, so an edited robot is
reloaded; set ``L1WBC_CACHE_DIR=`` (empty) to disable the disk cache. Nothing is ever
written next to the package data. An entry is written to a temporary file and renamed
into place, and checked when read (its version, every array's shape and dtype, the
metadata's kinds and sizes): a truncated or foreign entry is rebuilt and replaced.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

CACHE_VERSION = 2
"""Version of a cache entry's layout (entries of another version are rebuilt)."""
DEFAULT_FRACTION = 0.05
"""Share of a mesh's triangles kept by default [-]."""
MIN_TRIANGLES = 150
"""Meshes are never decimated below this many triangles."""


@dataclass(frozen=True)
class MeshData:
    """A triangle mesh: ``vertices`` (n, 3) float32 [m] and ``faces`` (m, 3) uint32."""

    vertices: np.ndarray = field(compare=False)
    faces: np.ndarray = field(compare=False)

    @property
    def nbytes(self) -> int:
        """Size of the arrays as sent to the viewer [bytes]."""
        return int(self.vertices.nbytes + self.faces.nbytes)


@dataclass(frozen=True)
class VisualPart:
    """One visual geometry object of the robot, fixed in its parent joint's frame.

    Attributes:
        name: the geometry object's name (unique within the robot).
        joint: name of the parent joint (in the locked, reduced model).
        placement: pose of the geometry in the joint frame (4x4, m).
        kind: ``mesh``, ``box`` (size = x, y, z lengths [m]), ``cylinder`` (length, radius
            [m], axis along the placement's z) or ``sphere`` (radius [m]).
        size: dimensions [m], see ``kind`` (empty for meshes).
        rgba: the URDF material colour (0..1).
        mesh: the decimated mesh (``kind == "mesh"`` only).
    """

    name: str
    joint: str
    placement: np.ndarray = field(compare=False)
    kind: str
    size: tuple[float, ...]
    rgba: tuple[float, ...]
    mesh: MeshData | None = field(default=None, compare=False)


def decimate(vertices: np.ndarray, faces: np.ndarray, fraction: float) -> MeshData:
    """The mesh with about ``max(fraction * m, MIN_TRIANGLES)`` of its m triangles."""
    vertices = np.asarray(vertices, dtype=np.float32)
    faces = np.asarray(faces, dtype=np.int64)
    target = max(int(fraction * len(faces)), MIN_TRIANGLES)
    if len(faces) > target:
        try:
            import fast_simplification
        except ImportError:
            vertices, faces = _cluster(vertices, faces, target)
        else:
            vertices, faces = fast_simplification.simplify(
                vertices, faces.astype(np.int32), target_reduction=1.0 - target / len(faces))
    return MeshData(np.ascontiguousarray(vertices, dtype=np.float32),
                    np.ascontiguousarray(faces, dtype=np.uint32))


def _cluster(vertices: np.ndarray, faces: np.ndarray, target: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering on a grid whose cell is bisected until <= ``target`` faces."""
    extent = float(np.ptp(vertices, axis=0).max()) or 1.0
    lo, hi = extent / 2000.0, extent / 2.0
    best = None
    for _ in range(10):
        cell = np.sqrt(lo * hi)
        v, f = _cluster_once(vertices, faces, cell)
        if len(f) <= target:
            best, hi = (v, f), cell
        else:
            lo = cell
    return best if best is not None else _cluster_once(vertices, faces, hi)


def _cluster_once(vertices: np.ndarray, faces: np.ndarray, cell: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    cells = np.floor((vertices - vertices.min(axis=0)) / cell).astype(np.int64)
    n = cells.max(axis=0) + 1
    keys = (cells[:, 0] * n[1] + cells[:, 1]) * n[2] + cells[:, 2]
    _, label, counts = np.unique(keys, return_inverse=True, return_counts=True)
    label = label.ravel()
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, label, vertices)
    f = label[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[keep]
    m = len(counts)
    _, first = np.unique((np.sort(f, axis=1) * np.array([m * m, m, 1])).sum(axis=1),
                         return_index=True)  # drop duplicate triangles
    f = f[np.sort(first)]
    return (sums / counts[:, None]).astype(np.float32), f


def cache_dir() -> Path | None:
    """The disk cache folder for decimated meshes (None: disabled)."""
    env = os.environ.get("L1WBC_CACHE_DIR")
    if env is not None:
        return Path(env) / "meshes" if env else None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "l1wbc" / "meshes"


def _package_dirs() -> list[str]:
    from robots.urdf import example_robot_data_dir

    robots_dir = example_robot_data_dir()
    return [] if robots_dir is None else [str(robots_dir.parents[1]), str(robots_dir)]


def _cache_key(spec, fraction: float) -> str:
    from robots.urdf import resolve

    h = hashlib.sha256(f"{CACHE_VERSION} {fraction!r} {spec!r}".encode())
    urdf = resolve(spec.urdf, "robot.urdf")
    h.update(urdf.read_bytes())
    if spec.srdf:
        h.update(resolve(spec.srdf, "robot.srdf").read_bytes())
    text = urdf.read_text(errors="replace")
    for ref in sorted(set(part.split('"')[0] for part in text.split('filename="')[1:])):
        path = _find_mesh(ref)
        stat = path.stat() if path is not None else None
        h.update(f"{ref} {stat.st_size if stat else -1} {stat.st_mtime_ns if stat else -1}"
                 .encode())
    return h.hexdigest()[:24]


def _find_mesh(ref: str) -> Path | None:
    rel = ref.removeprefix("package://")
    for base in _package_dirs():
        if (Path(base) / rel).is_file():
            return Path(base) / rel
    return None


@functools.lru_cache(maxsize=8)
def visual_parts(spec, fraction: float = DEFAULT_FRACTION) -> tuple[VisualPart, ...]:
    """The decimated visual geometry of ``spec`` (a UrdfRobotSpec), memory/disk cached."""
    folder = cache_dir()
    key = _cache_key(spec, fraction)
    entry = None if folder is None else folder / f"{_file_name(spec.name)}-{key}.npz"
    if entry is not None:
        parts = _read(entry)
        if parts is not None:
            return parts
    parts = _load(spec, fraction)
    if entry is not None:
        _write(entry, parts)  # replaces an entry that did not read back whole
    return parts


def _file_name(name: str) -> str:
    """``name`` (a robot's, read from a log) as a plain file name: characters other than
    letters, digits, ``.``, ``_``, ``-`` become ``_``, no leading dot, its last 64 (a
    path's informative end; the entry's key hashes the full spec, so two names never
    share an entry)."""
    safe = "".join(c if c.isascii() and (c.isalnum() or c in "._-") else "_" for c in name)
    return safe[-64:].lstrip(".") or "robot"


def _load(spec, fraction: float) -> tuple[VisualPart, ...]:
    """Build the parts from the URDF with Pinocchio (the slow path)."""
    import coal
    import pinocchio as pin

    from robots.urdf import keyframe, load_model, resolve

    model = load_model(spec)
    q = keyframe(model, spec)
    geom = pin.buildGeomFromUrdf(model, str(resolve(spec.urdf, "robot.urdf")),
                                 pin.GeometryType.VISUAL, package_dirs=_package_dirs(),
                                 mesh_loader=coal.CachedMeshLoader())
    if spec.locked_joints:
        ids = [model.getJointId(j) for j in spec.locked_joints]
        model, geom = pin.buildReducedModel(model, geom, ids, q)
    meshes: dict[tuple, MeshData] = {}
    parts = []
    for obj in geom.geometryObjects:
        shape, kind, size, mesh = obj.geometry, "", (), None
        if isinstance(shape, coal.BVHModelBase):
            key = (obj.meshPath, tuple(np.round(obj.meshScale, 9)))
            if key not in meshes:
                tri = shape.tri_indices
                faces = np.fromiter((tri(k)[i] for k in range(shape.num_tris) for i in range(3)),
                                    dtype=np.int64, count=3 * shape.num_tris).reshape(-1, 3)
                meshes[key] = decimate(shape.vertices(), faces, fraction)
            kind, mesh = "mesh", meshes[key]
        elif isinstance(shape, coal.Box):
            kind, size = "box", tuple(float(v) for v in 2.0 * shape.halfSide)
        elif isinstance(shape, coal.Cylinder):
            kind, size = "cylinder", (2.0 * float(shape.halfLength), float(shape.radius))
        elif isinstance(shape, coal.Sphere):
            kind, size = "sphere", (float(shape.radius),)
        else:
            continue  # capsules, cones, height fields: none in the built-in robots
        parts.append(VisualPart(name=obj.name, joint=model.names[obj.parentJoint],
                                placement=obj.placement.homogeneous.copy(), kind=kind,
                                size=size, rgba=tuple(float(c) for c in obj.meshColor),
                                mesh=mesh))
    return tuple(parts)


def _write(path: Path, parts: tuple[VisualPart, ...]) -> None:
    """Store ``parts`` at ``path`` atomically (a temporary file renamed into place; a
    failed write, e.g. a full disk, leaves neither it nor the temporary file)."""
    arrays: dict[str, np.ndarray] = {}
    meta, ids = [], {}
    for part in parts:
        entry = {"name": part.name, "joint": part.joint, "kind": part.kind,
                 "size": list(part.size), "rgba": list(part.rgba),
                 "placement": part.placement.ravel().tolist(), "mesh": None}
        if part.mesh is not None:
            k = ids.setdefault(id(part.mesh), len(ids))
            arrays[f"v{k}"], arrays[f"f{k}"] = part.mesh.vertices, part.mesh.faces
            entry["mesh"] = k
        meta.append(entry)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(
                {"version": CACHE_VERSION, "parts": meta})), **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError:
        pass  # a read-only or full cache only costs the next process the slow path
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


KINDS = {"mesh": 0, "box": 3, "cylinder": 2, "sphere": 1}
"""Geometry kinds of a cache entry and the number of their ``size`` entries."""


def _read(path: Path) -> tuple[VisualPart, ...] | None:
    """The parts cached at ``path``, or None when there is no entry or it is not one
    :func:`_write` wrote whole (truncated, of another version, with arrays or metadata
    of the wrong shape): the caller then rebuilds it."""
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {name: data[name] for name in data.files if name != "meta"}
        return _parts(meta, arrays)
    except Exception:  # noqa: BLE001 - any unreadable entry is rebuilt, never fatal
        return None


def _parts(meta: object, arrays: dict[str, np.ndarray]) -> tuple[VisualPart, ...] | None:
    """The parts of one cache entry's metadata and arrays, None if they are not valid."""
    if not isinstance(meta, dict) or meta.get("version") != CACHE_VERSION or not \
            isinstance(meta.get("parts"), list):
        return None
    meshes: dict[int, MeshData] = {}
    parts = []
    for e in meta["parts"]:
        k = e["mesh"]
        if e["kind"] not in KINDS or len(e["size"]) != KINDS[e["kind"]] or \
                len(e["rgba"]) != 4 or len(e["placement"]) != 16 or \
                (k is None) != (e["kind"] != "mesh"):
            return None
        if k is not None and k not in meshes:
            mesh = MeshData(arrays[f"v{k}"], arrays[f"f{k}"])
            if not _valid_mesh(mesh):
                return None
            meshes[k] = mesh
        placement = np.array(e["placement"], float).reshape(4, 4)
        numbers = [*e["size"], *e["rgba"]]
        if not np.isfinite(placement).all() or not all(
                isinstance(x, int | float) and np.isfinite(x) for x in numbers):
            return None
        parts.append(VisualPart(name=str(e["name"]), joint=str(e["joint"]),
                                placement=placement, kind=e["kind"],
                                size=tuple(float(x) for x in e["size"]),
                                rgba=tuple(float(x) for x in e["rgba"]),
                                mesh=None if k is None else meshes[k]))
    return tuple(parts)


def _valid_mesh(mesh: MeshData) -> bool:
    """Vertices (n, 3) finite float32, faces (m, 3) uint32 indexing them."""
    v, f = mesh.vertices, mesh.faces
    return (v.dtype == np.float32 and v.ndim == 2 and v.shape[1] == 3
            and bool(np.isfinite(v).all()) and f.dtype == np.uint32 and f.ndim == 2
            and f.shape[1] == 3 and (f.size == 0 or int(f.max()) < len(v)))

"""A sweep's output folder: the manifest, Parquet part files, compaction, the reader, the lock.

Layout of ``DIR``:

* ``sweep.json``: the sweep's manifest (axes, controllers, digest, the ordered case list);
* ``parts/part-*.parquet``: rows as they complete, one small file per batch, each written
  to a temporary name and atomically renamed into place, so a crash or Ctrl-C loses only
  the cases in flight and never leaves a half-written file under a final name;
* ``results.parquet``: the compacted rows (written the same way when a run finishes);
* ``quarantine/``: files that could not be read (or a ``results.parquet`` another sweep
  wrote), moved aside by ``--resume`` instead of deleted; their rows are computed again;
* ``workers.log``: what the local worker processes write to stdout/stderr;
* ``.lock``: held (``flock``) by the sweep running on the folder: a second one is refused.

Every Parquet file this module writes carries the sweep's digest in its schema metadata
(``l1wbc.sweep_digest``). Only files with the digest of the folder's sweep are read,
merged and (parts, after compaction) removed: a ``part-*.parquet`` from anywhere else is
left where it is and never merged.

:func:`read_results` concatenates the compacted file and the parts and keeps one row per
(case id, controller), so a crash between compaction and the removal of the parts cannot
duplicate a row.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from scenarios.schema import ScenarioError
from scenarios.sweep.inputs import changed_inputs
from scenarios.sweep.spec import Sweep

try:
    import fcntl
except ImportError:  # not POSIX: sweeps are not locked
    fcntl = None  # type: ignore[assignment]

MANIFEST = "sweep.json"
RESULTS = "results.parquet"
PARTS = "parts"
QUARANTINE = "quarantine"
LOCK = ".lock"
WORKER_LOG = "workers.log"
KEY = ["case_id", "controller"]
REQUIRED_COLUMNS = (*KEY, "status")
MARKER = b"l1wbc.sweep_digest"
"""Schema-metadata key of the digest of the sweep that wrote a Parquet file."""
MANIFEST_FIELDS = {"digest": str, "controllers": list, "cases": list, "axes": list}

Notify = Callable[[str], None]


def warn(message: str) -> None:
    """Tell the user about a file the sweep will not use (one ``l1wbc:`` line on stderr)."""
    print(f"l1wbc: {message}", file=sys.stderr, flush=True)


# --- the lock --------------------------------------------------------------------------


@contextlib.contextmanager
def lock(out: Path) -> Iterator[None]:
    """Hold ``out/.lock`` (an exclusive ``flock``) while the block runs.

    Raises:
        ScenarioError: another process holds it (a sweep is running on ``out``), or the
            folder cannot be created or written.
    """
    out = Path(out)
    check_sweep_folder(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        handle = open(out / LOCK, "a+")  # noqa: SIM115 - closed below, after the block
    except OSError as exc:
        raise ScenarioError("--out", str(out), f"cannot be created or written "
                            f"({exc.strerror or exc})") from None
    if fcntl is None:
        with handle:
            yield
        return
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "unknown"
            raise ScenarioError("--out", str(out), f"is in use by another l1wbc sweep "
                                f"(pid {holder}); wait for it to finish or choose another "
                                "folder") from None
        handle.truncate(0)
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def check_sweep_folder(out: Path) -> None:
    """ScenarioError on ``--out`` unless ``out`` is new, empty, or a sweep's folder (it
    holds ``sweep.json``, or only the ``.lock`` of a sweep stopped before writing it):
    a folder of the user's, or a run's, is refused before anything in it is touched."""
    out = Path(out)
    if not out.is_dir():
        return
    try:
        names = {p.name for p in out.iterdir()}
    except OSError as exc:
        raise ScenarioError("--out", str(out), f"cannot be read: {exc.strerror}") from None
    if not names or MANIFEST in names or (names == {LOCK} and _is_sweep_lock(out / LOCK)):
        return
    if "run.json" in names:
        raise ScenarioError("--out", str(out), "holds the results of an l1wbc run (run.json);"
                            " a sweep does not replace them: give another folder")
    raise ScenarioError("--out", str(out), f"holds files an l1wbc sweep did not write (no "
                        f"{MANIFEST}); give a new or empty folder, or remove them")


def _is_sweep_lock(path: Path) -> bool:
    """Whether ``path`` is what :func:`lock` writes: a process id and a newline."""
    try:
        text = path.read_bytes()[:32]
    except OSError:
        return False
    return text.endswith(b"\n") and text[:-1].isdigit()


# --- the manifest ----------------------------------------------------------------------


def write_manifest(out: Path, sweep: Sweep) -> None:
    """Write ``sweep.json`` (with the ordered cases) atomically."""
    out.mkdir(parents=True, exist_ok=True)
    manifest = sweep.manifest() | {"cases": [[c.case_id, c.params] for c in sweep.cases]}
    _atomic_bytes(out / MANIFEST, json.dumps(manifest, indent=1, default=str).encode())


def read_manifest(out: Path) -> dict:
    """The manifest of a sweep folder; a ScenarioError if there is none or it is unreadable."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise ScenarioError("DIR", str(out), f"holds no sweep results (no {MANIFEST})")
    manifest, reason = _load_manifest(path)
    if manifest is None:
        raise ScenarioError("DIR", str(out), f"has an unreadable {MANIFEST} ({reason}); "
                            "`l1wbc sweep SWEEP --out DIR --resume` quarantines and rebuilds it")
    return manifest


def _load_manifest(path: Path) -> tuple[dict | None, str]:
    """``(manifest, "")``, or ``(None, why it is unusable)``."""
    try:
        manifest = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        return None, f"{type(exc).__name__}: {exc}"
    if not isinstance(manifest, dict):
        return None, f"a JSON {type(manifest).__name__}, not an object"
    for name, kind in MANIFEST_FIELDS.items():
        if not isinstance(manifest.get(name), kind):
            return None, f"no {name} {kind.__name__}"
    return manifest, ""


# --- preparing a folder ----------------------------------------------------------------


def prepare(out: Path, sweep: Sweep, resume: bool, notify: Notify = warn
            ) -> set[tuple[str, str]]:
    """Check ``out`` against ``sweep``; return the (case id, controller) rows already done.

    With ``resume``, a ``sweep.json``, ``results.parquet`` or part file that cannot be read
    (or a ``results.parquet`` of another sweep) is moved to ``out/quarantine`` and its rows
    count as not done; part files another sweep wrote are left in place and not used.
    Call it holding :func:`lock`.
    """
    out = Path(out)
    existing = (out / MANIFEST).exists() or (out / RESULTS).exists() or bool(
        _part_files(out))
    if existing and not resume:
        raise ScenarioError("--out", str(out), "already holds sweep results; pass --resume "
                            "to complete them or choose another folder")
    if (out / MANIFEST).exists():
        manifest, reason = _load_manifest(out / MANIFEST)
        if manifest is None:
            moved = quarantine(out, out / MANIFEST)
            notify(f"{out / MANIFEST} is unreadable ({reason}); moved to {moved} and "
                   "rebuilt from the sweep file")
        elif manifest["digest"] != sweep.digest:
            before = manifest.get("inputs")
            changed = changed_inputs(before, sweep.inputs) if isinstance(before, dict) else []
            if changed:  # the TOML is the same, a file a case loads is not
                raise ScenarioError("--resume", str(out), "was written when "
                                    f"{', '.join(changed)} had other contents: restore "
                                    "it or use another --out")
            raise ScenarioError("--resume", str(out), f"was written by a different sweep "
                                f"(digest {manifest['digest']} != {sweep.digest}); use "
                                "another --out")
    write_manifest(out, sweep)
    if not existing:
        return set()
    loaded = _collect(out, sweep.digest, notify, repair=True)
    expected = {(c.case_id, name) for c in sweep.cases for name in sweep.controllers}
    frame = loaded.frame
    return set(zip(frame["case_id"], frame["controller"], strict=True)) & expected


def quarantine(out: Path, path: Path) -> Path:
    """Move ``path`` into ``out/quarantine`` (never overwriting) and return its new path."""
    folder = Path(out) / QUARANTINE
    folder.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%S")
    for i in itertools.count():
        target = folder / (f"{stamp}-{path.name}" if i == 0 else f"{stamp}-{i}-{path.name}")
        if not target.exists():
            os.replace(path, target)
            return target
    raise AssertionError("unreachable")  # pragma: no cover


# --- writing ---------------------------------------------------------------------------


class PartWriter:
    """Writes completed rows as atomically renamed Parquet part files under ``out/parts``.

    Every part carries ``digest`` (the sweep's) in its schema metadata.
    """

    def __init__(self, out: Path, digest: str) -> None:
        self.folder = Path(out) / PARTS
        self.folder.mkdir(parents=True, exist_ok=True)
        self.digest = digest
        self._prefix = f"part-{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}"
        self._seq = itertools.count()

    def write(self, rows: list[dict[str, Any]]) -> Path | None:
        """Write ``rows`` as one part file; return its path (None when there are none)."""
        if not rows:
            return None
        path = self.folder / f"{self._prefix}-{next(self._seq):06d}.parquet"
        # every column of every row: from_pylist alone takes the columns of the FIRST row,
        # and a pd row (no QP columns) first would drop a QP row's diagnostics
        columns = list(dict.fromkeys(key for row in rows for key in row))
        table = pa.Table.from_pylist([{key: row.get(key) for key in columns} for row in rows])
        _atomic_table(path, table, self.digest)
        return path


def compact(out: Path, digest: str, notify: Notify = warn) -> Path:
    """Fold this sweep's part files into ``results.parquet``, then remove those parts."""
    out = Path(out)
    loaded = _collect(out, digest, notify, repair=False)
    merged = [p for p in loaded.used if p.parent.name == PARTS]
    if not merged:
        return out / RESULTS
    _atomic_table(out / RESULTS, pa.Table.from_pandas(loaded.frame, preserve_index=False),
                  digest)
    for part in merged:
        part.unlink(missing_ok=True)
    return out / RESULTS


# --- reading ---------------------------------------------------------------------------


def read_results(out: Path, order: bool = True, notify: Notify = warn) -> pd.DataFrame:
    """All rows of a sweep folder, one per (case id, controller), in case order.

    Only files written by the folder's sweep are read; an unreadable one is skipped with a
    notice (``--resume`` quarantines it and computes its rows again).
    """
    out = Path(out)
    manifest = read_manifest(out)
    frame = _collect(out, manifest["digest"], notify, repair=False).frame
    if order and len(frame):
        rank = {str(cid): i for i, (cid, *_) in enumerate(manifest["cases"])}
        ctrl = {c: i for i, c in enumerate(manifest["controllers"])}
        frame = frame.assign(_c=frame["case_id"].map(rank), _k=frame["controller"].map(ctrl))
        frame = frame.sort_values(["_c", "_k"], kind="stable").drop(columns=["_c", "_k"])
    return frame.reset_index(drop=True)


@dataclass
class _Loaded:
    """Rows read from a folder and the files they came from."""

    frame: pd.DataFrame
    used: list[Path] = field(default_factory=list)


def _collect(out: Path, digest: str, notify: Notify, repair: bool) -> _Loaded:
    """The rows of ``out`` written by the sweep ``digest``.

    An unreadable file is quarantined (``repair``) or skipped with a notice; a foreign
    ``results.parquet`` is quarantined (``repair``: ours will replace it) or ignored; foreign
    parts are ignored (and, with ``repair``, reported), never moved.
    """
    frames, used, foreign = [], [], []
    for path in ([out / RESULTS] if (out / RESULTS).exists() else []) + _part_files(out):
        table, problem = _read_own(path, digest)
        if table is not None:
            used.append(path)
            if table.num_rows:
                frames.append(table.to_pandas())
        elif problem == "foreign" and path.name != RESULTS:
            foreign.append(path.name)
        elif repair:
            moved = quarantine(out, path)
            what = "was not written by this sweep" if problem == "foreign" else \
                f"is unreadable ({problem})"
            notify(f"{path} {what}; moved to {moved}, its rows will be computed again")
        elif problem != "foreign":
            notify(f"skipping {path}: unreadable ({problem}); `l1wbc sweep ... --resume` "
                   "quarantines it and computes its rows again")
    if foreign and repair:
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3
                                          else "")
        notify(f"ignoring {len(foreign)} part file(s) in {out / PARTS} not written by this "
               f"sweep (left in place, not merged): {shown}")
    if not frames:
        return _Loaded(pd.DataFrame(columns=[*KEY, "status", "error", "wall_time_s"]), used)
    frame = pd.concat(frames, ignore_index=True).drop_duplicates(KEY, keep="first")
    return _Loaded(frame, used)


def _read_own(path: Path, digest: str) -> tuple[pa.Table | None, str]:
    """``(table, "")`` for a readable file of sweep ``digest``; else ``(None, problem)``.

    ``problem`` is ``"foreign"`` for a readable Parquet file without this sweep's digest,
    otherwise why the file cannot be used.
    """
    try:
        if not path.is_file():
            return None, "not a regular file"
        metadata = pq.read_schema(path).metadata or {}
        if metadata.get(MARKER) != digest.encode():
            return None, "foreign"
        table = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - any corruption (ArrowInvalid, OSError, ...)
        return None, f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    missing = [c for c in REQUIRED_COLUMNS if c not in table.column_names]
    if missing:
        return None, f"no {', '.join(missing)} column"
    return table, ""


def _part_files(out: Path) -> list[Path]:
    folder = out / PARTS
    return sorted(folder.glob("part-*.parquet")) if folder.is_dir() else []


def _atomic_table(path: Path, table: pa.Table, digest: str) -> None:
    metadata = dict(table.schema.metadata or {}) | {MARKER: digest.encode()}
    table = table.replace_schema_metadata(metadata)
    with _atomic(path) as handle:
        pq.write_table(table, handle)


def _atomic_bytes(path: Path, data: bytes) -> None:
    with _atomic(path) as handle:
        handle.write(data)


@contextlib.contextmanager
def _atomic(path: Path) -> Iterator[Any]:
    """A binary handle on a temporary file that becomes ``path`` (synced, renamed) when
    the block ends; if anything fails (a full disk, a file-size limit) the temporary
    file is removed and ``path`` is as it was."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)

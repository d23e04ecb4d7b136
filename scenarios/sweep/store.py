"""A sweep's output folder: the manifest, Parquet part files, compaction and the reader.

Layout of ``DIR``:

* ``sweep.json``: the sweep's manifest (axes, controllers, digest, the ordered case list);
* ``parts/*.parquet``: rows as they complete, one small file per batch, each written to a
  temporary name and atomically renamed into place, so a crash or Ctrl-C loses only the
  cases in flight and never leaves a half-written file under a final name;
* ``results.parquet``: the compacted rows (written the same way when a run finishes).

:func:`read_results` concatenates the compacted file and the parts and keeps one row per
(case id, controller), so a crash between compaction and the removal of the parts cannot
duplicate a row.
"""

from __future__ import annotations

import itertools
import json
import os
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from scenarios.schema import ScenarioError
from scenarios.sweep.spec import Sweep

MANIFEST = "sweep.json"
RESULTS = "results.parquet"
PARTS = "parts"
KEY = ["case_id", "controller"]


def write_manifest(out: Path, sweep: Sweep) -> None:
    """Write ``sweep.json`` (with the ordered cases) atomically."""
    out.mkdir(parents=True, exist_ok=True)
    manifest = sweep.manifest() | {"cases": [[c.case_id, c.params] for c in sweep.cases]}
    _atomic_bytes(out / MANIFEST, json.dumps(manifest, indent=1, default=str).encode())


def read_manifest(out: Path) -> dict:
    """The manifest of a sweep folder, or a ScenarioError if there is none."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise ScenarioError("DIR", str(out), f"holds no sweep results (no {MANIFEST})")
    return json.loads(path.read_text())


def prepare(out: Path, sweep: Sweep, resume: bool) -> set[tuple[str, str]]:
    """Check ``out`` against ``sweep``; return the (case id, controller) rows already done."""
    out = Path(out)
    existing = (out / MANIFEST).is_file()
    if existing and not resume:
        raise ScenarioError("--out", str(out), "already holds sweep results; pass --resume "
                            "to complete them or choose another folder")
    if existing:
        digest = read_manifest(out).get("digest")
        if digest != sweep.digest:
            raise ScenarioError("--resume", str(out), f"was written by a different sweep "
                                f"(digest {digest} != {sweep.digest}); use another --out")
    write_manifest(out, sweep)
    if not existing:
        return set()
    frame = read_results(out, order=False)
    return set(zip(frame["case_id"], frame["controller"], strict=True))


class PartWriter:
    """Writes completed rows as atomically renamed Parquet part files under ``out/parts``."""

    def __init__(self, out: Path) -> None:
        self.folder = Path(out) / PARTS
        self.folder.mkdir(parents=True, exist_ok=True)
        self._prefix = f"part-{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}"
        self._seq = itertools.count()

    def write(self, rows: list[dict[str, Any]]) -> Path | None:
        """Write ``rows`` as one part file; return its path (None when there are none)."""
        if not rows:
            return None
        path = self.folder / f"{self._prefix}-{next(self._seq):06d}.parquet"
        _atomic_table(path, pa.Table.from_pylist(rows))
        return path


def compact(out: Path) -> Path:
    """Fold the part files into ``results.parquet``, then remove them."""
    out = Path(out)
    parts = _part_files(out)
    if not parts:
        return out / RESULTS
    frame = read_results(out)
    _atomic_table(out / RESULTS, pa.Table.from_pandas(frame, preserve_index=False))
    for part in parts:
        part.unlink(missing_ok=True)
    return out / RESULTS


def read_results(out: Path, order: bool = True) -> pd.DataFrame:
    """All rows of a sweep folder, one per (case id, controller), in case order."""
    out = Path(out)
    files = ([out / RESULTS] if (out / RESULTS).is_file() else []) + _part_files(out)
    frames = [pq.read_table(f).to_pandas() for f in files]
    frames = [f for f in frames if len(f)]
    if not frames:
        return pd.DataFrame(columns=[*KEY, "status", "error", "wall_time_s"])
    frame = pd.concat(frames, ignore_index=True).drop_duplicates(KEY, keep="first")
    if order:
        manifest = read_manifest(out)
        rank = {cid: i for i, (cid, _) in enumerate(manifest["cases"])}
        ctrl = {c: i for i, c in enumerate(manifest["controllers"])}
        frame = frame.assign(_c=frame["case_id"].map(rank), _k=frame["controller"].map(ctrl))
        frame = frame.sort_values(["_c", "_k"], kind="stable").drop(columns=["_c", "_k"])
    return frame.reset_index(drop=True)


def _part_files(out: Path) -> list[Path]:
    folder = out / PARTS
    return sorted(folder.glob("part-*.parquet")) if folder.is_dir() else []


def _atomic_table(path: Path, table: pa.Table) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as handle:
        pq.write_table(table, handle)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def _atomic_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)

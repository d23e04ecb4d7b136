"""Output folders that appear whole or not at all, and say which run wrote them.

A run writes into a staging folder next to its output folder
(``.<name>.l1wbc-partial-<id>``), then renames it into place: a reader (or a run killed
half-way, even by SIGKILL or a full disk) sees either the previous complete result or the
new complete result, never a mix. Every output folder holds ``run.json``: the run's id,
its time, the command, the scenario and the controllers run, and the list of its files.

An existing ``--out`` folder is replaced only if ``run.json`` says l1wbc wrote it; a
folder holding anything else (a user's files, a sweep's results) is refused before any
simulation (exit 2), so a user's own files are never overwritten. A run holds a lock on
its output folder (:mod:`scenarios.folder_lock`) from before it simulates until it has
published: a second run into the same folder is refused (exit 2) and touches nothing.
Staging folders are removed only when their owner is gone: by the next run holding the
lock (their owner would hold it), or, where file locks do not work, when the process id
in their name no longer runs.

A full disk or a file-size limit (ENOSPC, EDQUOT, EFBIG) while writing removes the
staging folder and leaves ``out`` as it was; the command line reports it in one line
with its own exit code (:data:`scenarios.cli.EXIT_NO_SPACE`).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import sys
import tempfile
import time
import uuid
from pathlib import Path
from types import TracebackType

from scenarios import folder_lock
from scenarios.schema import ScenarioError

MARKER = "run.json"
"""The file that marks a folder as written by l1wbc."""
SWEEP_MANIFEST = "sweep.json"
"""The file that marks a sweep's folder (:mod:`scenarios.sweep.store`)."""
_PARTIAL = ".l1wbc-partial-"
_OLD = ".l1wbc-old-"
NO_SPACE = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
"""``errno`` values of a write that failed for want of space (a full disk, a quota, the
file-size limit of ``ulimit -f``)."""
MAX_FILE_NAME = 200
"""Longest file or folder name written [bytes] (file systems allow 255)."""


def safe_stem(spec: str) -> str:
    """A file name for a controller spec: ``l1pd@qp_force`` stays, a plug-in path
    ``l1pd@dir/my.py:Cls`` becomes ``l1pd@my.py-Cls``; other unsafe characters -> ``_``."""
    name, sep, allocator = spec.partition("@")
    if sep:
        module, colon, cls = allocator.rpartition(":")
        if colon:
            allocator = f"{Path(module).name}-{cls}"
        spec = f"{name}@{allocator}"
    stem = "".join(c if c.isalnum() or c in "._@-" else "_" for c in spec).lstrip(".")
    return stem[:MAX_FILE_NAME] or "run"


class OutputFolder:
    """``with OutputFolder(out, ...) as folder:`` write into ``folder``; on success it
    becomes ``out`` atomically, on any exception it is removed and ``out`` is untouched.

    Args:
        out: the output folder the user asked for.
        record: what ``run.json`` records besides the id, time, command and files
            (e.g. the scenario name and the controllers run).
    """

    def __init__(self, out: Path, record: dict | None = None) -> None:
        self.out = Path(out).absolute()
        self.record = dict(record or {})
        self.run_id = f"{os.getpid()}-{uuid.uuid4().hex[:12]}"
        self.staging = self.out.parent / f".{self.out.name}{_PARTIAL}{self.run_id}"
        self._lock = folder_lock.hold(self.out)
        check_writable(self.out)

    def __enter__(self) -> Path:
        locked = self._lock.__enter__()  # another run on this folder: ScenarioError
        try:
            check_writable(self.out)  # again, now that no other run can change it
            self._remove_stale(locked)
            self.staging.mkdir(parents=False)
        except OSError as exc:
            self._lock.__exit__(None, None, None)
            raise ScenarioError("--out", str(self.out), f"cannot be written: "
                                f"{exc.strerror}") from None
        except BaseException:
            self._lock.__exit__(None, None, None)
            raise
        return self.staging

    def _remove_stale(self, locked: bool) -> None:
        """Remove staging and old folders of earlier runs into ``out`` whose owner is gone:
        all of them while the lock is held (a live owner would hold it), else those
        whose process id no longer runs."""
        for pattern in (_PARTIAL, _OLD):
            for stale in self.out.parent.glob(f".{self.out.name}{pattern}*"):
                pid = stale.name.rpartition(pattern)[2].partition("-")[0]
                if locked or not (pid.isdigit() and folder_lock.pid_alive(int(pid))):
                    shutil.rmtree(stale, ignore_errors=True)

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if kind is not None:
                shutil.rmtree(self.staging, ignore_errors=True)
                return
            try:
                self._publish()
            except OSError as error:
                shutil.rmtree(self.staging, ignore_errors=True)
                if error.errno in NO_SPACE:
                    raise  # the command line's one line and exit code for a full disk
                raise ScenarioError("--out", str(self.out), f"could not be written: "
                                    f"{error.strerror}") from None
        finally:
            self._lock.__exit__(None, None, None)

    def _publish(self) -> None:
        files = sorted(str(p.relative_to(self.staging)) for p in self.staging.rglob("*")
                       if p.is_file())
        record = {"tool": "l1wbc", "run_id": self.run_id,
                  "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                  "command": sys.argv, **self.record, "files": files}
        write_atomic(self.staging / MARKER, json.dumps(record, indent=2))
        if self.out.exists():
            old = self.out.parent / f".{self.out.name}{_OLD}{self.run_id}"
            os.rename(self.out, old)
            os.rename(self.staging, self.out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(self.staging, self.out)


def check_writable(out: Path) -> None:
    """Raise ScenarioError (key ``--out``) unless ``out`` can become l1wbc's output folder:
    a new path, or a folder l1wbc wrote (``run.json``), in a writable parent."""
    out = Path(out).absolute()
    if len(out.name.encode()) > MAX_FILE_NAME:
        raise ScenarioError("--out", str(out), f"has a name longer than {MAX_FILE_NAME} bytes")
    if out.exists() and not out.is_dir():
        raise ScenarioError("--out", str(out), "exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        if (out / SWEEP_MANIFEST).is_file():
            raise ScenarioError("--out", str(out), f"holds the results of an l1wbc sweep "
                                f"({SWEEP_MANIFEST}); a run does not replace them: give "
                                "another folder")
        raise ScenarioError("--out", str(out), f"holds files l1wbc did not write (no "
                            f"{MARKER}); give a new or empty folder, or remove them")
    if out.is_dir() and os.path.ismount(out):
        raise ScenarioError("--out", str(out), "is a mount point: a run publishes its folder "
                            "by a rename, which cannot replace one; give a folder inside it")
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError("--out", str(out), f"cannot be created: {exc.strerror}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ScenarioError("--out", str(out), f"its folder {parent} is not writable")


MAX_NAME = 255
"""Longest name of one path component most file systems take [bytes]."""


def check_file_destination(path: Path, flag: str) -> Path:
    """Raise ScenarioError naming ``flag`` and ``path`` unless a file can be written at
    ``path``: not a folder, in an existing folder where a file can be created (tried by
    creating and removing a probe file, so read-only file systems and /proc count too).
    Returns ``path``. Called before any simulation, for every file a command will write."""
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(flag, str(path), "is a folder; give a file name")
    if len(path.name.encode()) > MAX_NAME:
        raise ScenarioError(flag, str(path), f"has a name longer than {MAX_NAME} bytes")
    folder = path.absolute().parent
    if not folder.is_dir():
        reason = "is not a folder" if folder.exists() else "does not exist"
        raise ScenarioError(flag, str(path), f"cannot be written: its folder {folder} "
                            f"{reason}")
    _probe(folder, flag, path)
    return path


def check_folder_destination(path: Path, flag: str) -> Path:
    """Raise ScenarioError naming ``flag`` and ``path`` unless ``path`` is a folder files
    can be written into, or one that can be created (its nearest existing parent takes a
    probe file). Nothing is created. Returns ``path``."""
    path = Path(path)
    absolute = path.absolute()
    if absolute.exists() and not absolute.is_dir():
        raise ScenarioError(flag, str(path), "exists and is not a folder")
    existing = absolute
    while not existing.exists():
        if len(existing.name.encode()) > MAX_NAME:
            raise ScenarioError(flag, str(path), f"has a name longer than {MAX_NAME} bytes")
        existing = existing.parent
    if not existing.is_dir():
        raise ScenarioError(flag, str(path), f"cannot be created: {existing} is not a folder")
    _probe(existing, flag, path)
    return path


def _probe(folder: Path, flag: str, path: Path) -> None:
    """Create and remove an empty file in ``folder``; ScenarioError if that fails."""
    try:
        fd, name = tempfile.mkstemp(prefix=".l1wbc-probe-", dir=folder)
    except OSError as exc:
        raise ScenarioError(flag, str(path), f"cannot be written: no file can be created "
                            f"in {folder} ({exc.strerror})") from None
    os.close(fd)
    os.unlink(name)


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex[:8]}")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()

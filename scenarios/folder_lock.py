"""An exclusive lock on an output folder that is replaced by a rename (``l1wbc run``).

The folder itself cannot hold the lock (it is renamed away when a run publishes), so the
lock is a file next to it, ``.<name>.l1wbc-lock``, held with ``flock`` while the run
writes. The kernel releases a ``flock`` when its process dies, even by SIGKILL, so a lock
left by a killed run never blocks the next one. The file is removed when the lock is
released; a process that opened it just before is detected (the path no longer names the
file it locked) and tries again, so two processes never both hold it.

Where ``flock`` is not available (not POSIX, or a file system without locks), the lock
is held in name only: :func:`hold` yields ``False`` and the caller falls back on checking
process ids.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from scenarios.schema import ScenarioError

try:
    import fcntl
except ImportError:  # not POSIX
    fcntl = None  # type: ignore[assignment]

SUFFIX = ".l1wbc-lock"
ATTEMPTS = 20
"""Tries to take a lock file that another process is removing at the same moment."""


def lock_path(out: Path) -> Path:
    """The lock file of output folder ``out``: ``.<name>.l1wbc-lock`` next to it."""
    out = Path(out).absolute()
    return out.parent / f".{out.name}{SUFFIX}"


@contextlib.contextmanager
def hold(out: Path, key: str = "--out", what: str = "run") -> Iterator[bool]:
    """Hold the lock of ``out`` while the block runs; yields whether a real ``flock`` is
    held. ScenarioError on ``key`` when another l1wbc process holds it."""
    path = lock_path(out)
    fd = _acquire(path, out, key, what)
    if fd is None:
        yield False
        return
    try:
        yield True
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)  # still ours: a waiting process re-checks the path (_acquire)
        os.close(fd)  # releases the flock


def _acquire(path: Path, out: Path, key: str, what: str) -> int | None:
    """The descriptor of the locked ``path``; None if locks are unsupported here."""
    if fcntl is None:
        return None
    for _ in range(ATTEMPTS):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ScenarioError(key, str(out), f"cannot be locked: {exc.strerror} "
                                f"({path})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_pid(fd)
            os.close(fd)
            raise ScenarioError(key, str(out), f"is in use by another l1wbc {what} (pid "
                                f"{holder}); wait for it to finish or choose another "
                                "folder") from None
        except OSError:  # a file system without locks (ENOLCK, EOPNOTSUPP)
            os.close(fd)
            return None
        if _same_file(fd, path):
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)  # its holder removed it as we opened it: take the new one
    raise ScenarioError(key, str(out), f"cannot be locked: {path} keeps changing")


def _same_file(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the file open as ``fd``."""
    try:
        a, b = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _read_pid(fd: int) -> str:
    """The pid the lock's holder wrote into it ("unknown" if none)."""
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        return "unknown"
    return text if text.isdigit() else "unknown"


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this machine (one we may not signal counts)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):
        return False
    except PermissionError:
        return True
    return True

"""Local worker processes that die with the sweep that started them, however it dies.

The local engine's pool is a ``forkserver`` (a child of the sweep), the workers (children
of the forkserver) and multiprocessing's resource tracker (a child of the sweep). Left to
themselves they outlive a sweep killed with SIGKILL, SIGTERM or SIGHUP: every worker holds
the forkserver's "alive" pipe and both ends of its task queue, so neither the forkserver
nor the workers ever see an end of file, and all of them keep the sweep's stdout and stderr
open (a caller reading those pipes waits forever). Three independent mechanisms end them:

1. the forkserver imports :mod:`scenarios.sweep._forkserver_guard` first (a preload
   module), which asks Linux to SIGKILL it when the sweep dies (``PR_SET_PDEATHSIG``);
2. each worker asks the same about the forkserver (its parent) in :func:`worker_init`,
   so the forkserver's death kills the workers: a chain that needs no Python code to run;
3. each worker also runs :func:`watch` on the sweep's pid (a ``pidfd``, or polling where
   there is none): it exits as soon as the sweep has exited, on any POSIX system.

The forkserver listens on a socket in multiprocessing's ``pymp-*`` folder under
``$TMPDIR``, which only the sweep's exit handlers remove. After a SIGKILL of the sweep the
orphaned workers remove it: their parent-death signal is SIGTERM, whose handler (and the
watch) removes the folder once the worker's parent or the sweep is gone, then exits.

Workers send their stdout to ``/dev/null`` and their stderr to a log file (``workers.log``
of the sweep folder), and the forkserver its stdout to ``/dev/null``, so that nothing but
the sweep process itself and the short-lived helpers hold the caller's pipes. The resource
tracker exits by itself once every process holding its pipe is gone.
"""

from __future__ import annotations

import contextlib
import os
import select
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator

PARENT_ENV = "L1WBC_SWEEP_PID"
"""Set (to the sweep's pid) while the forkserver starts; read by the forkserver guard."""
PR_SET_PDEATHSIG = 1
POLL_S = 0.25
"""Polling period of :func:`watch` where there is no ``pidfd`` [s]."""
EXIT_ORPHANED = 70
"""Exit status of a child whose sweep has gone."""


def set_parent_death_signal(signum: int = signal.SIGKILL) -> bool:
    """Have the kernel send ``signum`` to this process when its parent exits (Linux only).

    Note that "parent" is the thread that forked this process: start children from a
    thread that lives as long as the process (the main thread). Returns True when set.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signum), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def alive(pid: int) -> bool:
    """True while a process ``pid`` exists (a zombie counts as existing)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def watch(pid: int, exit_code: int = EXIT_ORPHANED,
          cleanup: Callable[[], None] | None = None) -> threading.Thread | None:
    """End this process (``os._exit``) as soon as process ``pid`` has exited, after
    ``cleanup()`` if given.

    Uses a ``pidfd`` (Linux 5.3+: exact, no polling, immune to pid reuse), else polls every
    ``POLL_S``. Exits at once if ``pid`` is already gone. Returns the daemon thread.
    """
    try:
        fd: int | None = os.pidfd_open(pid)
    except ProcessLookupError:
        _exit(exit_code, cleanup)
    except (AttributeError, OSError):  # no pidfd_open (not Linux, old kernel)
        fd = None
        if not alive(pid):
            _exit(exit_code, cleanup)

    def run() -> None:
        if fd is not None:
            select.select([fd], [], [])  # readable once the process has exited
        else:
            while alive(pid):
                time.sleep(POLL_S)
        _exit(exit_code, cleanup)

    thread = threading.Thread(target=run, name=f"l1wbc-watch-{pid}", daemon=True)
    thread.start()
    return thread


def _exit(code: int, cleanup: Callable[[], None] | None) -> None:
    if cleanup is not None:
        with contextlib.suppress(Exception):
            cleanup()
    os._exit(code)


def redirect_fd(fd: int, target: str | None) -> None:
    """Point file descriptor ``fd`` (1 or 2) at the file ``target`` (None: ``/dev/null``).

    The file is appended to; one that cannot be opened means ``/dev/null``.
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    try:
        new = os.open(target or os.devnull, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    except OSError:
        new = os.open(os.devnull, os.O_WRONLY)
    os.dup2(new, fd)
    os.close(new)


def worker_init(sweep_pid: int, log_path: str | None, temp_dir: str | None = None) -> None:
    """Initializer of a local worker: ignore Ctrl-C, die with the sweep, keep off its pipes.

    Args:
        sweep_pid: the sweep process (whose death ends this worker).
        log_path: where the worker's stderr goes (None: ``/dev/null``).
        temp_dir: multiprocessing's ``pymp-*`` folder of the sweep, removed by an orphaned
            worker (see the module docstring); None: nothing to remove.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    parent = os.getppid()

    def cleanup() -> None:
        if temp_dir is not None:
            shutil.rmtree(temp_dir, ignore_errors=True)

    def orphaned(signum: int, frame: object) -> None:
        # the parent-death signal, or a SIGTERM from the pool while the sweep lives: only
        # an orphan (its forkserver, or the sweep, gone) removes the sweep's folder
        _exit(EXIT_ORPHANED, cleanup if os.getppid() != parent or not alive(sweep_pid)
              else None)

    signal.signal(signal.SIGTERM, orphaned)
    set_parent_death_signal(signal.SIGTERM)  # the forkserver (or, with spawn, the sweep)
    if os.getppid() != parent:  # it died before the request: too late for the kernel
        _exit(EXIT_ORPHANED, cleanup)
    watch(sweep_pid, cleanup=cleanup)
    redirect_fd(1, None)
    redirect_fd(2, log_path)


def guard_forkserver() -> None:
    """Run in the forkserver (see the module docstring): die with the sweep that started it.

    Acts only in a direct child of the process named by ``PARENT_ENV``, i.e. the
    forkserver started by :func:`forkserver_environment`; anywhere else it does nothing.
    """
    expected = os.environ.get(PARENT_ENV, "")
    if not expected.isdigit() or int(expected) != os.getppid():
        return
    set_parent_death_signal(signal.SIGKILL)
    if os.getppid() != int(expected):  # the sweep died before the request
        os._exit(EXIT_ORPHANED)
    redirect_fd(1, None)  # stderr stays: the forkserver's own tracebacks (it dies with us)


@contextlib.contextmanager
def forkserver_environment() -> Iterator[None]:
    """While the block starts the forkserver, tell it (``PARENT_ENV``) who its sweep is.

    Only from the main thread: ``PR_SET_PDEATHSIG`` fires when the *thread* that started
    the forkserver ends, so from any other thread the workers' :func:`watch` must do.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = os.environ.get(PARENT_ENV)
    os.environ[PARENT_ENV] = str(os.getpid())
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop(PARENT_ENV, None)
        else:
            os.environ[PARENT_ENV] = previous

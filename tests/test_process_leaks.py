"""Children of ``l1wbc`` die with it, however it dies (issue 8, class 3).

Only the ``l1wbc`` process itself is signalled (never its process group): its local pool
(forkserver, workers, resource tracker) or its meshcat server must then be gone within a
few seconds, and the caller reading its stdout must reach the end of file.
"""

from __future__ import annotations

import os
import pty
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO

import psutil
import pytest

ROOT = Path(__file__).resolve().parents[1]
GONE_WITHIN_S = 5.0
SWEEP = ('name = "leak"\nbase = "paper-fig4"\ncontrollers = ["pd@qp_force"]\n[set]\n'
         'duration = 10.0\n[[axis]]\nkey = "plant.object_mass"\nstart = 2.5\nstop = 20.0\n'
         'num = 64\n')
"""64 runs on 2 workers, one row at a time (a QP allocator is never batched): about 30 s of
work on a fast, idle machine, so the sweep is still running when it is killed and when a
second sweep tries the lock. (With ``pd`` alone the rows run batched: 24 of them took
2.7 s, and the second sweep found the folder free.)"""


def _l1wbc(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "scenarios", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, **kwargs)


def _descendants_once(proc: subprocess.Popen, ready, timeout: float = 60.0
                      ) -> list[psutil.Process]:
    """The process tree below ``proc`` as soon as ``ready(tree)`` holds."""
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + timeout
    while True:
        assert proc.poll() is None, f"l1wbc ended early: {proc.stderr.read().decode()}"
        tree = parent.children(recursive=True)
        if ready(tree):
            return tree
        assert time.monotonic() < deadline, f"never ready: {tree}"
        time.sleep(0.05)


def _survivors(procs: list[psutil.Process], timeout: float) -> list[psutil.Process]:
    deadline = time.monotonic() + timeout
    while True:
        alive = [p for p in procs if _running(p)]
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.05)


def _running(proc: psutil.Process) -> bool:
    try:
        return proc.is_running() and proc.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _reaches_eof(pipe: IO[bytes], timeout: float) -> bool:
    """True when reading ``pipe`` to its end finishes within ``timeout`` s."""
    done = threading.Event()

    def drain() -> None:
        pipe.read()
        done.set()

    threading.Thread(target=drain, daemon=True).start()
    return done.wait(timeout)


def _cleanup(procs: list[psutil.Process]) -> None:
    for p in procs:
        try:
            p.kill()
        except psutil.NoSuchProcess:
            pass


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM, signal.SIGHUP],
                         ids=["SIGKILL", "SIGTERM", "SIGHUP"])
def test_killing_only_the_sweep_process_ends_its_whole_pool(tmp_path, signum):
    path = tmp_path / "leak.toml"
    path.write_text(SWEEP)
    out = tmp_path / "out"
    temp = tmp_path / "tmp"  # the sweep's $TMPDIR: multiprocessing's pymp-* folder is here
    temp.mkdir()
    proc = _l1wbc("sweep", str(path), "--out", str(out), "--workers", "2", "--no-progress",
                  env={**os.environ, "TMPDIR": str(temp)})
    tree: list[psutil.Process] = []
    try:
        # forkserver + resource tracker below l1wbc, two workers below the forkserver
        tree = _descendants_once(proc, lambda t: sum(p.ppid() != proc.pid for p in t) >= 2)
        if signum == signal.SIGTERM:  # meanwhile, the folder is locked against a 2nd sweep
            second = subprocess.run([sys.executable, "-m", "scenarios", "sweep", str(path),
                                     "--out", str(out), "--resume", "--no-progress"],
                                    cwd=ROOT, capture_output=True, text=True, timeout=60)
            assert second.returncode == 2, second.stderr
            assert "is in use by another l1wbc sweep" in second.stderr
            assert "Traceback" not in second.stderr
        os.kill(proc.pid, signum)  # this process only, not its group
        proc.wait(timeout=GONE_WITHIN_S)
        survivors = _survivors(tree, GONE_WITHIN_S)
        assert not survivors, [(p.pid, p.cmdline()[-1][:60]) for p in survivors]
        assert _reaches_eof(proc.stdout, GONE_WITHIN_S), "a child still holds stdout"
        assert _reaches_eof(proc.stderr, GONE_WITHIN_S), "a child still holds stderr"
        assert not list(temp.iterdir()), "a sweep's temporary folder was left behind"
        if signum != signal.SIGKILL:  # a stop signal stops the sweep cleanly
            assert proc.returncode == 128 + signum
    finally:
        if proc.poll() is None:
            proc.kill()
        _cleanup(tree)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _port_free(port: int, timeout: float = GONE_WITHIN_S) -> bool:
    """True once ``port`` can be bound on 127.0.0.1 (the kernel may take a moment after
    the listening process died), within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        with socket.socket() as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as servers bind
            try:
                sock.bind(("127.0.0.1", port))
                return True
            except OSError:
                if time.monotonic() > deadline:
                    return False
        time.sleep(0.1)


def test_kill_9_of_run_viz_ends_the_meshcat_server_and_frees_its_port(tmp_path):
    pytest.importorskip("meshcat")
    port = _free_port()
    args = ["run", "paper-fig4", "--controller", "pd", "--set", "duration=0.5", "--viz",
            "--viz-port", str(port), "--out", str(tmp_path / "first")]
    controller, terminal = pty.openpty()  # a terminal on stdin: it waits for Enter
    proc = _l1wbc(*args, stdin=terminal)
    os.close(terminal)
    tree: list[psutil.Process] = []
    try:
        url = None
        for line in proc.stdout:
            if line.startswith(b"meshcat viewer: "):
                url = line.split()[2].decode()
                break
        assert url == f"http://127.0.0.1:{port}/static/", proc.stderr.read().decode()
        tree = psutil.Process(proc.pid).children(recursive=True)
        assert any("robots.viz._serve" in " ".join(p.cmdline()) for p in tree)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=GONE_WITHIN_S)
        survivors = _survivors(tree, GONE_WITHIN_S)
        assert not survivors, [p.cmdline() for p in survivors]
        assert _reaches_eof(proc.stdout, GONE_WITHIN_S)
        assert _port_free(port)
    finally:
        os.close(controller)
        if proc.poll() is None:
            proc.kill()
        _cleanup(tree)
    again = subprocess.run([sys.executable, "-m", "scenarios", *args[:-1],
                            str(tmp_path / "second"), "--viz-once"], cwd=ROOT, capture_output=True,
                           text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert again.returncode == 0, again.stderr
    assert f"meshcat viewer: http://127.0.0.1:{port}/static/" in again.stdout

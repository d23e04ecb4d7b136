"""``l1wbc run`` shows its progress on a terminal, and nothing of it elsewhere: the installed
console script in a pseudo-terminal, from a folder of the test's own."""

from __future__ import annotations

import fcntl
import os
import pty
import select
import struct
import subprocess
import termios
import time
from pathlib import Path

from scenarios.build import load_scenario
from scenarios.runner import PROGRESS_EVERY_S, simulate
from tests.cli_helpers import EXE, installed

RUN = ["run", "b1z1-reach", "--controller", "l1pd", "--set", "duration=2.4"]
LONG_RUN = [*RUN[:-1], "duration=20"]
"""Long enough in wall-clock time (well over PROGRESS_DELAY_S) on a fast machine for the bar:
with the compiled contact plant an 8 s run simulated in about 2.5 s and the bar, due 2 s
in, did not show."""


def _in_a_terminal(args: list[str], cwd: Path, timeout: float = 240) -> tuple[int, str]:
    """Run the installed l1wbc with a pseudo-terminal as its stdout and stderr."""
    leader, follower = pty.openpty()
    # a terminal of 120 x 30 (a bare pseudo-terminal has 0 columns: nothing would fit)
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 120, 0, 0))
    process = subprocess.Popen([str(EXE), *args], cwd=cwd, stdin=subprocess.DEVNULL,
                               stdout=follower, stderr=follower, env=dict(os.environ))
    os.close(follower)
    chunks, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([leader], [], [], 1.0)
        if ready:
            try:
                data = os.read(leader, 65536)
            except OSError:  # the child closed its end
                break
            if not data:
                break
            chunks.append(data)
        elif process.poll() is not None:
            break
    os.close(leader)
    return process.wait(timeout=30), b"".join(chunks).decode(errors="replace")


def test_a_run_reports_its_simulated_time_to_a_callback() -> None:
    s = load_scenario("z1-rail-reach", ["duration=0.3"])
    seen: list[float] = []
    simulate(s, "pd", seen.append)
    assert seen == sorted(seen) and abs(seen[-1] - 0.3) < 1e-9
    assert len(seen) >= int(0.3 / PROGRESS_EVERY_S)  # every 50 ms of simulated time


def test_the_installed_run_draws_a_bar_on_a_terminal_only(tmp_path: Path) -> None:
    code, text = _in_a_terminal([*LONG_RUN, "--out", "shown"], tmp_path)
    assert code == 0, text
    assert "b1z1-reach l1pd:" in text and "s simulated" in text and "/20.00 s" in text
    piped = installed(*RUN, "--out", "piped", cwd=tmp_path)
    assert piped.returncode == 0, piped.stderr
    assert "s simulated" not in piped.stderr + piped.stdout  # a log file gets no bar

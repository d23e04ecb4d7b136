"""Plug-ins run code: one that exits, raises or returns the wrong shape is one message,
and the other runs are kept (issue "Hardening", class 5)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from scenarios import cli
from scenarios.output import MARKER
from tests.cli_helpers import EXE, FAST, ROOT, installed

# --- class 5: plug-ins run code ---------------------------------------------------------------


def test_a_plugin_that_exits_on_import_is_one_error(tmp_path: Path, capsys) -> None:
    (tmp_path / "evil.py").write_text("import sys\nsys.exit(0)\n")
    code = cli.main(["run", "paper-fig4", *FAST, "--controller", f"l1pd@{tmp_path}/evil.py:X",
                     "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "exited: SystemExit" in err and not (tmp_path / "out").exists()


def test_a_file_plugin_loads_from_the_scenario_folder_through_the_installed_cli(
        tmp_path: Path) -> None:
    project = tmp_path / "project"
    project.mkdir()
    shutil.copy(ROOT / "examples" / "custom_allocator.py", project / "my_alloc.py")
    (project / "limits.toml").write_text(
        'name = "plugin-run"\ncontrollers = ["l1pd"]\nduration = 0.3\n'
        '[controller]\nallocator = "my_alloc.py:SmoothEffortAllocator"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    exe = EXE
    result = subprocess.run([str(exe), "run", str(project / "limits.toml"), "--out", "res"],
                            capture_output=True, text=True, cwd=elsewhere, timeout=120)
    assert result.returncode == 0, result.stderr
    assert (elsewhere / "res" / "l1pd.npz").is_file()


PLUGINS = '''
from wbc.allocation import JacobianTranspose


class Raiser(JacobianTranspose):
    """Raises on its 100th tick (t = 0.099 s)."""

    def __init__(self, effort_limit=None, solver=None):
        super().__init__(effort_limit)
        self.ticks = 0

    def allocate(self, force, kin):
        self.ticks += 1
        if self.ticks == 100:
            raise RuntimeError("a deliberate failure\\non two lines")
        return super().allocate(force, kin)


class BadReset(JacobianTranspose):
    def __init__(self, effort_limit=None, solver=None):
        super().__init__(effort_limit)

    def reset(self, robot):
        raise KeyError("no reset")


class Exiter(JacobianTranspose):
    def __init__(self, effort_limit=None, solver=None):
        super().__init__(effort_limit)

    def allocate(self, force, kin):
        import sys

        sys.exit(0)


class WrongShape(JacobianTranspose):
    def __init__(self, effort_limit=None, solver=None):
        super().__init__(effort_limit)

    def allocate(self, force, kin):
        result = super().allocate(force, kin)
        result.tau = result.tau[:1]
        return result
'''


def test_a_plugin_that_raises_part_way_stops_its_run_and_keeps_every_result(
        tmp_path: Path) -> None:
    (tmp_path / "raiser.py").write_text(PLUGINS)
    result = installed("run", "paper-fig4", "--controller", "pd", "--controller",
                        "l1pd@raiser.py:Raiser", "--set", "duration=0.5", "--out", "r1",
                        cwd=tmp_path)
    assert result.returncode == cli.EXIT_DIVERGED == 1, result.stderr
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr
    failed = [line for line in result.stderr.splitlines() if "failed at" in line]
    assert failed == ["l1wbc: l1pd@raiser.py:Raiser failed at t = 0.099 s: the allocator "
                      "'raiser.py:Raiser' raised RuntimeError in allocate() (a deliberate "
                      "failure on two lines); stopped (the log keeps the 99 control steps "
                      "before)"]
    out = tmp_path / "r1"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["pd"]["status"] == "ok" and metrics["pd"]["final_time_s"] == 0.499
    assert metrics["l1pd@raiser.py:Raiser"]["status"] == "error"
    assert metrics["l1pd@raiser.py:Raiser"]["final_time_s"] == pytest.approx(0.099)
    from scenarios.log import RunLog

    log = RunLog.load(out / "l1pd@raiser.py-Raiser.npz")
    assert len(log.t) == 100 and log.status == "error" and "t = 0.099 s" in log.message
    assert (out / "pd.npz").is_file() and (out / "paper-fig4.png").is_file()
    assert (out / MARKER).is_file()


@pytest.mark.parametrize(("plugin", "needle"), [
    ("BadReset", "failed at t = 0.000 s: the allocator 'raiser.py:BadReset' raised KeyError "
                 "in reset() ('no reset'); stopped (before the first control step)"),
    ("WrongShape", "raised ValueError in allocate() (allocate() returned tau of shape (1,), "
                   "expected (2,))"),
    ("Exiter", "failed at t = 0.000 s: the allocator 'raiser.py:Exiter' raised SystemExit in "
               "allocate() (0); stopped (before the first control step)"),
])
def test_a_plugin_that_fails_at_the_start_or_returns_the_wrong_shape_is_one_line(
        plugin: str, needle: str, tmp_path: Path) -> None:
    (tmp_path / "raiser.py").write_text(PLUGINS)
    result = installed("run", "paper-fig4", "--controller", f"l1pd@raiser.py:{plugin}",
                        "--set", "duration=0.2", "--out", "r1", cwd=tmp_path)
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert sum(needle in line for line in result.stderr.splitlines()) == 1, result.stderr
    metrics = json.loads((tmp_path / "r1" / "metrics.json").read_text())
    assert metrics[f"l1pd@raiser.py:{plugin}"]["status"] == "error"

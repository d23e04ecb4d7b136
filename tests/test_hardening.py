"""Bad input and faults: one message, a distinct exit code, nothing outside --out, results
that appear whole or not at all (issue "Hardening", classes 1, 2, 4, 5, 6, 8)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scenarios import cli
from scenarios.config import Scenario
from scenarios.output import MARKER

ROOT = Path(__file__).resolve().parent.parent
L1WBC = [sys.executable, "-m", "scenarios"]
FAST = ["--controller", "pd", "--set", "duration=0.05"]


def l1wbc(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([*L1WBC, *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, env=env)


def tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


# --- class 1: files outside the output folder ------------------------------------------------


@pytest.mark.parametrize("name", ["../escape", "/tmp/l1wbc-escape", "", ".hidden", "a/b",
                                  "x" * 101])
def test_unsafe_names_are_refused_and_nothing_is_written(name: str, tmp_path: Path,
                                                         capsys) -> None:
    work = tmp_path / "work"
    work.mkdir()
    before = tree(tmp_path)
    code = cli.main(["run", "paper-fig4", *FAST, "--set", f'name="{name}"', "--out",
                     str(work / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("l1wbc: error: name = ") and "Traceback" not in err
    assert tree(tmp_path) == before
    assert not Path("/tmp/l1wbc-escape.png").exists()


# --- class 2: results appear whole, and a user's files are never overwritten ---------------


def test_a_user_folder_is_never_overwritten(tmp_path: Path, capsys) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    assert cli.main(["run", "paper-fig4", *FAST, "--out", str(out)]) == 2
    assert "holds files l1wbc did not write" in capsys.readouterr().err
    assert tree(out) == {"notes.txt"} and (out / "notes.txt").read_text() == "my notes"


def test_a_rerun_killed_mid_run_leaves_the_old_result_whole(tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = l1wbc("run", "paper-fig4", "--controller", "pd", "--set", "duration=0.2",
                  "--out", str(out), cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    old = json.loads((out / MARKER).read_text())
    old_files = tree(out)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([*L1WBC, "run", "paper-fig4", "--controller", "pd", "--controller",
                             "l1pd", "--set", "duration=10.0", "--out", str(out)], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    staging = list(tmp_path.glob(".out.l1wbc-partial-*"))
    deadline = time.monotonic() + 60
    while not staging and time.monotonic() < deadline:  # the run has started writing
        time.sleep(0.2)
        staging = list(tmp_path.glob(".out.l1wbc-partial-*"))
    time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert staging, "the run never created its staging folder"
    assert json.loads((out / MARKER).read_text())["run_id"] == old["run_id"]
    assert tree(out) == old_files  # the old result, whole: no file of the killed run
    third = l1wbc("run", "paper-fig4", "--controller", "pd", "--set", "duration=0.2",
                  "--out", str(out), cwd=tmp_path)
    assert third.returncode == 0, third.stderr
    assert json.loads((out / MARKER).read_text())["run_id"] != old["run_id"]
    assert not list(tmp_path.glob(".out.l1wbc-*"))  # the killed run's staging is gone


def test_run_json_says_which_run_wrote_what(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert cli.main(["run", "paper-fig4", *FAST, "--out", str(out)]) == 0
    record = json.loads((out / MARKER).read_text())
    assert record["tool"] == "l1wbc" and record["controllers"] == ["pd"]
    assert set(record["files"]) | {MARKER} == tree(out)
    scenario = json.loads((out / "scenario.json").read_text())
    assert scenario["controllers"] == ["pd"]  # the controllers actually run


# --- class 4: exit codes ------------------------------------------------------------------------


def test_an_internal_error_has_its_own_exit_code_and_one_line(tmp_path: Path, capsys,
                                                              monkeypatch) -> None:
    from scenarios import report

    def broken(*args, **kwargs):
        raise RuntimeError("a deliberate bug")

    monkeypatch.setattr(report, "simulate", broken)
    code = cli.main(["run", "paper-fig4", *FAST, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INTERNAL == 4
    assert err.count("\n") == 1 and "internal error: RuntimeError: a deliberate bug" in err
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_an_unwritable_out_is_bad_input_before_any_simulation(tmp_path: Path, capsys,
                                                              monkeypatch) -> None:
    from scenarios import report

    monkeypatch.setattr(report, "simulate", lambda *a: pytest.fail("simulated anyway"))
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert cli.main(["run", "paper-fig4", *FAST, "--out", str(blocker / "out")]) == 2
    assert "--out" in capsys.readouterr().err


def test_design_checks_report_a_numerical_failure_instead_of_crashing(monkeypatch) -> None:
    import numpy.linalg

    from scenarios import checks
    from scenarios.build import load_scenario

    def singular(*args, **kwargs):
        raise numpy.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(checks, "design_report", singular)
    reports = checks.controller_reports(load_scenario("paper-fig4"), ["l1pd"])
    result = reports["l1pd"].checks[0]
    assert result.name == "design_checks" and not result.passed and "Singular" in result.detail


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
    exe = Path(sys.executable).parent / "l1wbc"
    result = subprocess.run([str(exe), "run", str(project / "limits.toml"), "--out", "res"],
                            capture_output=True, text=True, cwd=elsewhere, timeout=120)
    assert result.returncode == 0, result.stderr
    assert (elsewhere / "res" / "l1pd.npz").is_file()


# --- class 6 and 8: inputs that would pass and fail later; smaller ones ---------------------


@pytest.mark.parametrize(("override", "key"), [
    ("initial.base_x=1e20", "initial.base_x"),
    ("plant.substeps=100000000", "plant.substeps"),
    ("noise.seed=9223372036854775808", "noise.seed"),
    ("command.delta=[50.0, 0.0]", "command.delta[0]"),
    ("controller.kpd=[[1.0]]", "controller.kpd"),
    ("duration=20000.0", "duration"),  # 2e7 steps: more control steps than a run may take
])
def test_values_that_could_only_fail_later_are_refused_up_front(override: str, key: str,
                                                                tmp_path: Path, capsys) -> None:
    code = cli.main(["run", "paper-fig4", "--controller", "pd", "--set", override, "--out",
                     str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and f"error: {key} = " in err and not (tmp_path / "out").exists()


def test_a_non_utf8_file_and_a_bad_port_are_bad_input(tmp_path: Path) -> None:
    bad = tmp_path / "latin1.toml"
    bad.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    result = l1wbc("run", str(bad), cwd=tmp_path)
    assert result.returncode == 2 and "is not UTF-8" in result.stderr
    assert "Traceback" not in result.stderr
    result = l1wbc("run", "paper-fig4", "--viz", "--viz-port", "70000", cwd=tmp_path)
    assert result.returncode == 2 and "70000 is outside" in result.stderr


# --- fuzz: random keys of the schema, values of the wrong kind or range -----------------------


def _leaf_keys(cls: type = Scenario, prefix: str = "") -> list[str]:
    import dataclasses

    keys = []
    for f in dataclasses.fields(cls):
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING \
            else f.default
        if dataclasses.is_dataclass(default):
            keys += _leaf_keys(type(default), f"{prefix}{f.name}.")
        else:
            keys.append(prefix + f.name)
    return keys


WRONG = st.one_of(
    st.sampled_from(['"text"', "true", "[]", "[1, 2, 3]", "{a = 1}", "-1", "0", "1e300",
                     "-1e300", "nan", "inf", "9223372036854775808", '"../../x"', "[[1.0]]",
                     '["pd@"]', '"qp_wbc"']),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.integers(min_value=-10**20, max_value=10**20).map(str),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(_leaf_keys()), value=WRONG)
def test_fuzzed_overrides_end_in_0_1_or_2_without_traceback_or_stray_files(
        key: str, value: str, tmp_path_factory, capsys) -> None:
    root = tmp_path_factory.mktemp("fuzz")
    out = root / "out"
    before = tree(root)
    args = ["run", "paper-fig4", "--controller", "pd", "--set", f"{key}={value}", "--set",
            "duration=0.05", "--out", str(out)]
    if key == "duration":
        args = args[:-4] + ["--out", str(out)]
    code = cli.main(args)
    err = capsys.readouterr().err
    assert code in (0, 1, 2), (key, value, err)
    assert "Traceback" not in err
    stray = {p for p in tree(root) - before if not (p == "out" or p.startswith("out/"))}
    assert not stray, (key, value, stray)
    if code == 2:
        assert err.startswith("l1wbc: error: ") and err.count("\n") == 1, err
    if code == 0:
        assert (out / MARKER).is_file()  # a run that succeeded published its folder whole


# --- review findings: defects a user hit ------------------------------------------------------


def _installed(*args: str, cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess:
    """The installed ``l1wbc`` (the console script), run from ``cwd``."""
    exe = Path(sys.executable).parent / "l1wbc"
    return subprocess.run([str(exe), *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


TWO_AXES = ["--set", 'robot.task_axes=["x","z"]', "--set", "command.delta=[0.1,0.05]"]


def test_a_urdf_robot_with_two_task_axes_checks_and_runs(tmp_path: Path) -> None:
    checked = _installed("check", "z1-rail-reach", *TWO_AXES, cwd=tmp_path)
    assert checked.returncode == 0, checked.stderr
    assert "Traceback" not in checked.stderr and "internal error" not in checked.stderr
    ran = _installed("run", "z1-rail-reach", "--controller", "pd", *TWO_AXES, "--set",
                     "duration=0.2", "--out", "res", cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    metrics = json.loads((tmp_path / "res" / "metrics.json").read_text())["pd"]
    assert metrics["status"] == "ok" and metrics["axes"] == ["x", "z"]


@pytest.mark.parametrize("unbuffered", ["1", ""])
@pytest.mark.parametrize("args", [["list"], ["check", "paper-fig4"]])
def test_a_reader_that_closes_the_pipe_ends_the_command_quietly(args: list[str],
                                                                unbuffered: str,
                                                                tmp_path: Path) -> None:
    read, write = os.pipe()  # stdout's reader is gone before the command prints a line
    os.close(read)
    exe = Path(sys.executable).parent / "l1wbc"
    try:
        result = subprocess.run([str(exe), *args], stdout=write, stderr=subprocess.PIPE,
                                text=True, cwd=tmp_path, timeout=120,
                                env={**os.environ, "PYTHONUNBUFFERED": unbuffered})
    finally:
        os.close(write)
    assert result.stderr == ""  # no "internal error", no "Exception ignored", no traceback
    assert result.returncode == cli.EXIT_BROKEN_PIPE == 141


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
    result = _installed("run", "paper-fig4", "--controller", "pd", "--controller",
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
    result = _installed("run", "paper-fig4", "--controller", f"l1pd@raiser.py:{plugin}",
                        "--set", "duration=0.2", "--out", "r1", cwd=tmp_path)
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert sum(needle in line for line in result.stderr.splitlines()) == 1, result.stderr
    metrics = json.loads((tmp_path / "r1" / "metrics.json").read_text())
    assert metrics[f"l1pd@raiser.py:{plugin}"]["status"] == "error"


def _one_error_line(result: subprocess.CompletedProcess, needle: str) -> None:
    assert result.returncode == cli.EXIT_BAD_INPUT, result.stderr
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("l1wbc: error: ")
    assert needle in result.stderr, result.stderr


RUN = ["run", "paper-fig4", "--controller", "pd", "--set", "duration=0.2", "--out", "res"]


@pytest.mark.parametrize(("flags", "needle"), [
    (["--html", "/proc/nope/x.html"], "--html = '/proc/nope/x.html': cannot be written: its "
                                      "folder /proc/nope does not exist"),
    (["--html", "/proc/x.html"], "--html = '/proc/x.html': cannot be written: no file can be "
                                 "created in /proc"),
    (["--html", "."], "--html = '.': is a folder"),
    (["--viz", "--viz-host", "192.0.2.1"], "--viz-host = '192.0.2.1': viewer host "
                                           "'192.0.2.1' is not an address of this machine"),
])
def test_a_run_destination_or_viewer_address_that_cannot_work_is_refused_before_the_run(
        flags: list[str], needle: str, tmp_path: Path) -> None:
    result = _installed(*RUN, *flags, cwd=tmp_path)
    _one_error_line(result, needle)
    assert result.stdout == "" and tree(tmp_path) == set()  # nothing ran, nothing written


def test_a_busy_viewer_port_is_refused_before_the_run(tmp_path: Path) -> None:
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = _installed(*RUN, "--viz", "--viz-once", "--viz-port", str(port),
                            cwd=tmp_path)
    _one_error_line(result, f"--viz-port = {port}: ")
    assert f"port {port} is already in use" in result.stderr
    assert result.stdout == "" and tree(tmp_path) == set()


def test_plot_destinations_that_cannot_be_written_are_bad_input(tmp_path: Path) -> None:
    assert _installed(*RUN, cwd=tmp_path).returncode == 0
    (tmp_path / "a-file").write_text("mine")
    before = tree(tmp_path)
    for flags, needle in [
        (["--out", "a-file"], "--out = 'a-file': exists and is not a folder"),
        (["--out", "/proc/x"], "--out = '/proc/x': cannot be written: no file can be created "
                               "in /proc"),
    ]:
        _one_error_line(_installed("plot", "res", *flags, cwd=tmp_path), needle)
    assert tree(tmp_path) == before and (tmp_path / "a-file").read_text() == "mine"


def test_sweep_flags_and_destinations_are_checked_before_anything_is_printed(
        tmp_path: Path) -> None:
    (tmp_path / "tiny.toml").write_text(
        'name = "tiny"\nbase = "paper-fig4"\ncontrollers = ["pd"]\n[set]\nduration = 0.2\n'
        '[[axis]]\nkey = "plant.object_mass"\nvalues = [2.5]\n')
    for flags, needle in [(["--workers", "0"], "--workers = 0: must be at least 1"),
                          (["--out", "/proc/sw"], "--out = '/proc/sw'")]:
        result = _installed("sweep", "tiny.toml", "--out", "sw", *flags, cwd=tmp_path)
        _one_error_line(result, needle)
        assert result.stdout == ""  # not even the "N cases x M controllers" header
    ran = _installed("sweep", "tiny.toml", "--out", "sw", "--workers", "1", "--no-progress",
                     cwd=tmp_path)
    assert ran.returncode == 0 and ran.stdout.startswith("sweep tiny: 1 cases"), ran.stderr
    before = tree(tmp_path)
    for png, needle in [("/proc/x.png", "--png = '/proc/x.png': cannot be written"),
                        ("sw", "--png = 'sw': is a folder")]:
        _one_error_line(_installed("sweep-plot", "sw", "--png", png, cwd=tmp_path), needle)
    assert tree(tmp_path) == before


@pytest.mark.parametrize(("key", "text", "needle"), [
    ("robot.urdf", '<robot name="x"><link name="a"></robot', "robot.urdf = 'bad.xml': is not "
                                                              "a loadable URDF"),
    ("robot.srdf", '<?xml version="1.0"?><robot name="x"><group_state', "robot.srdf = "
                                                                        "'bad.xml': is not "
                                                                        "a loadable SRDF"),
])
def test_a_malformed_robot_file_is_our_one_message_without_the_parser_s_own_lines(
        key: str, text: str, needle: str, tmp_path: Path) -> None:
    (tmp_path / "bad.xml").write_text(text)
    scenario = "z1-rail-reach" if key == "robot.urdf" else "b1z1-reach"
    _one_error_line(_installed("check", scenario, "--set", f'{key}="bad.xml"', cwd=tmp_path),
                    needle)

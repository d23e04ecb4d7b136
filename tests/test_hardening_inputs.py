"""Inputs that would pass and fail later are refused up front, with one message naming
the key; a fuzz over the schema (issue "Hardening", classes 6 and 8, and review
findings)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scenarios import cli
from scenarios.config import Scenario
from scenarios.output import MARKER
from tests.cli_helpers import installed, l1wbc, one_error_line, tree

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


TWO_AXES = ["--set", 'robot.task_axes=["x","z"]', "--set", "command.delta=[0.1,0.05]"]


def test_a_urdf_robot_with_two_task_axes_checks_and_runs(tmp_path: Path) -> None:
    checked = installed("check", "z1-rail-reach", *TWO_AXES, cwd=tmp_path)
    assert checked.returncode == 0, checked.stderr
    assert "Traceback" not in checked.stderr and "internal error" not in checked.stderr
    ran = installed("run", "z1-rail-reach", "--controller", "pd", *TWO_AXES, "--set",
                     "duration=0.2", "--out", "res", cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    metrics = json.loads((tmp_path / "res" / "metrics.json").read_text())["pd"]
    assert metrics["status"] == "ok" and metrics["axes"] == ["x", "z"]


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
    result = installed(*RUN, *flags, cwd=tmp_path)
    one_error_line(result, needle)
    assert result.stdout == "" and tree(tmp_path) == set()  # nothing ran, nothing written


def test_a_busy_viewer_port_is_refused_before_the_run(tmp_path: Path) -> None:
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = installed(*RUN, "--viz", "--viz-once", "--viz-port", str(port),
                            cwd=tmp_path)
    one_error_line(result, f"--viz-port = {port}: ")
    assert f"port {port} is already in use" in result.stderr
    assert result.stdout == "" and tree(tmp_path) == set()


def test_plot_destinations_that_cannot_be_written_are_bad_input(tmp_path: Path) -> None:
    assert installed(*RUN, cwd=tmp_path).returncode == 0
    (tmp_path / "a-file").write_text("mine")
    before = tree(tmp_path)
    for flags, needle in [
        (["--out", "a-file"], "--out = 'a-file': exists and is not a folder"),
        (["--out", "/proc/x"], "--out = '/proc/x': cannot be written: no file can be created "
                               "in /proc"),
    ]:
        one_error_line(installed("plot", "res", *flags, cwd=tmp_path), needle)
    assert tree(tmp_path) == before and (tmp_path / "a-file").read_text() == "mine"


def test_sweep_flags_and_destinations_are_checked_before_anything_is_printed(
        tmp_path: Path) -> None:
    (tmp_path / "tiny.toml").write_text(
        'name = "tiny"\nbase = "paper-fig4"\ncontrollers = ["pd"]\n[set]\nduration = 0.2\n'
        '[[axis]]\nkey = "plant.object_mass"\nvalues = [2.5]\n')
    for flags, needle in [(["--workers", "0"], "--workers = 0: must be at least 1"),
                          (["--out", "/proc/sw"], "--out = '/proc/sw'")]:
        result = installed("sweep", "tiny.toml", "--out", "sw", *flags, cwd=tmp_path)
        one_error_line(result, needle)
        assert result.stdout == ""  # not even the "N cases x M controllers" header
    ran = installed("sweep", "tiny.toml", "--out", "sw", "--workers", "1", "--no-progress",
                     cwd=tmp_path)
    assert ran.returncode == 0 and ran.stdout.startswith("sweep tiny: 1 cases"), ran.stderr
    before = tree(tmp_path)
    for png, needle in [("/proc/x.png", "--png = '/proc/x.png': cannot be written"),
                        ("sw", "--png = 'sw': is a folder")]:
        one_error_line(installed("sweep-plot", "sw", "--png", png, cwd=tmp_path), needle)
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
    one_error_line(installed("check", scenario, "--set", f'{key}="bad.xml"', cwd=tmp_path),
                    needle)

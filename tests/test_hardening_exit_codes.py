"""Exit codes: an internal error, bad input found before a run, a closed pipe, and no
space to write (issue 20, "Internal errors where a clear message belongs"; issue
"Hardening", class 4)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from scenarios import cli
from tests.cli_helpers import EXE, FAST, file_size_limit, installed, one_error_line, tree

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


@pytest.mark.parametrize("unbuffered", ["1", ""])
@pytest.mark.parametrize("args", [["list"], ["check", "paper-fig4"]])
def test_a_reader_that_closes_the_pipe_ends_the_command_quietly(args: list[str],
                                                                unbuffered: str,
                                                                tmp_path: Path) -> None:
    read, write = os.pipe()  # stdout's reader is gone before the command prints a line
    os.close(read)
    exe = EXE
    try:
        result = subprocess.run([str(exe), *args], stdout=write, stderr=subprocess.PIPE,
                                text=True, cwd=tmp_path, timeout=120,
                                env={**os.environ, "PYTHONUNBUFFERED": unbuffered})
    finally:
        os.close(write)
    assert result.stderr == ""  # no "internal error", no "Exception ignored", no traceback
    assert result.returncode == cli.EXIT_BROKEN_PIPE == 141


# --- no space to write: a full disk, a quota, ulimit -f -----------------------------------------

NO_SPACE = "l1wbc: error: cannot write the results: File too large (a full disk or quota, " \
           "or the file-size limit of ulimit -f); nothing half-written is kept"
LEFTOVERS = (".tmp", "l1wbc-partial", "l1wbc-old", "l1wbc-lock", "l1wbc-plot", "l1wbc-probe")


def _no_leftovers(root: Path) -> None:
    left = [p for p in tree(root) if any(mark in p for mark in LEFTOVERS)]
    assert not left, left


def test_a_run_beyond_the_file_size_limit_is_one_line_and_writes_nothing(
        tmp_path: Path) -> None:
    result = installed("run", "paper-fig4", *FAST, "--out", "res", cwd=tmp_path,
                       preexec_fn=file_size_limit(20_000))  # the figures are ~50 kB
    one_error_line(result, NO_SPACE, code=cli.EXIT_NO_SPACE)
    assert cli.EXIT_NO_SPACE == 5 and tree(tmp_path) == set()


def test_a_sweep_beyond_the_file_size_limit_leaves_no_temporary_file(tmp_path: Path) -> None:
    (tmp_path / "tiny.toml").write_text(
        'name = "tiny"\nbase = "paper-fig4"\ncontrollers = ["pd"]\n[set]\nduration = 0.1\n'
        '[[axis]]\nkey = "plant.object_mass"\nvalues = [2.5, 5.0]\n')
    result = installed("sweep", "tiny.toml", "--out", "sw", "--workers", "1", "--no-progress",
                       cwd=tmp_path, preexec_fn=file_size_limit(2_000))
    assert result.returncode == cli.EXIT_NO_SPACE, result.stderr
    assert "Traceback" not in result.stderr and NO_SPACE in result.stderr
    _no_leftovers(tmp_path)  # a 0-byte .part-*.tmp was once left in sweeps


def test_plot_and_an_html_replay_beyond_the_file_size_limit_leave_nothing_half_written(
        tmp_path: Path) -> None:
    """Variants: ``plot`` draws into a staging folder; ``--html`` (1.3 MB for the Z1) fails
    after the results (each file below the limit) are published."""
    assert installed("run", "paper-fig4", *FAST, "--out", "res", cwd=tmp_path).returncode == 0
    pngs = sorted((tmp_path / "res").glob("*.png"))
    for png in pngs:
        png.unlink()
    plot = installed("plot", "res", cwd=tmp_path, preexec_fn=file_size_limit(30_000))
    one_error_line(plot, NO_SPACE, code=cli.EXIT_NO_SPACE)
    assert not list((tmp_path / "res").glob("*.png"))
    _no_leftovers(tmp_path)
    html = installed("run", "z1-rail-reach", *FAST, "--out", "z1", "--html", "z1.html",
                     cwd=tmp_path, preexec_fn=file_size_limit(400_000))
    assert html.returncode == cli.EXIT_NO_SPACE, html.stderr
    assert html.stderr.strip().splitlines()[-1].startswith(NO_SPACE)
    assert (tmp_path / "z1" / "run.json").is_file() and not (tmp_path / "z1.html").exists()
    _no_leftovers(tmp_path)

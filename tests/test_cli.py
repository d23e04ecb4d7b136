"""The l1wbc command line: outputs, overrides, bad input and divergence."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenarios.cli import main
from scenarios.log import RunLog

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scenarios", *args], capture_output=True,
                          text=True, cwd=cwd or ROOT, timeout=300)


def test_run_writes_metrics_series_and_figure(tmp_path):
    out = tmp_path / "fig6"
    code = main(["run", "paper-fig6", "--controller", "l1pd", "--out", str(out),
                 "--set", "duration=3.0"])
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    m = metrics["l1pd"]
    for key in ("rms_error_mm", "max_error_mm", "ss_error_mm", "peak_effort", "settle_time_s"):
        assert key in m
    assert len(m["ss_error_mm"]) == 2 and len(m["peak_effort"]) == 2
    log = RunLog.load(out / "l1pd.npz")
    assert log.t.shape == (3000,) and log.sigma.shape == (3000, 4)
    for name in ("t", "q", "v", "X", "r", "u", "tau", "sigma"):
        assert name in log.arrays
    assert log.scenario["disturbance"]["amplitude"] == 5.0
    assert (out / "paper-fig6.png").stat().st_size > 10_000


def test_set_overrides_reach_the_simulation(tmp_path):
    main(["run", "paper-fig4", "--controller", "pd", "--out", str(tmp_path), "--set",
          "plant.object_mass=10.0", "--set", "duration=5.0", "--set", "command.delta=[0.1, 0.0]"])
    m = json.loads((tmp_path / "metrics.json").read_text())["pd"]
    assert m["ss_error_mm"][1] == pytest.approx((0.2 + 10.0) * 9.81, rel=0.05)
    log = RunLog.load(tmp_path / "pd.npz")
    np.testing.assert_allclose(log.r[-1] - log.r[0], [0.1, 0.0], atol=1e-12)


def test_list_names_every_builtin():
    result = _cli("list")
    assert result.returncode == 0
    for n in (3, 4, 5, 6, 7):
        assert f"paper-fig{n}" in result.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run", "paper-fig4", "--set", "plant.objet_mass=5"], "plant.objet_mass"),
        (["run", "paper-fig4", "--set", "plant.object_mass=-2"], "plant.object_mass = -2.0"),
        (["run", "paper-fig4", "--set", "plant.object_mass='heavy'"], "must be a number"),
        (["run", "paper-fig4", "--set", "duration=true"], "duration"),
        (["run", "paper-fig4", "--set", "controller.l1.a_m_block=[[0,1],[1,-1.4]]"], "a_m"),
        (["run", "paper-fig4", "--set", "command.delta=[0.0, 0.2]"], "out of the arm's reach"),
        (["run", "paper-fig4", "--set", "command.delta=[0.0, 0.147]"], "singularity"),
        (["run", "paper-fig4", "--set", "initial.theta_deg=90"], "initial.theta_deg"),
        (["run", "no/such/file.toml"], "no/such/file.toml"),
        (["run", "paper-fig4", "--controller", "lqr"], "lqr"),
        (["check", "paper-fig4", "--set", "controller.expected_mass=0"], "expected_mass"),
        (["run", "paper-fig4", "--set", "noise.seed=-1"], "noise.seed = -1"),
        (["check", "paper-fig4", "--set", "initial.theta_deg=nan"], "must be a finite number"),
        (["run", "paper-fig4", "--set", "command.delta=[nan, 0.0]"], "command.delta[0]"),
        (["run", "paper-fig4", "--set", "controller.l1.omega_range=[0.5, 1e308]"],
         "omega_range"),
        (["run", "paper-fig4", "--set", "faults.sensor_delay_steps=1000000000"],
         "faults.sensor_delay_steps"),
        (["run", "paper-fig4", "--set", "duration=1e9"], "duration = 1000000000.0"),
        (["run", "paper-fig4", "--set", "duration=9e4"], "control steps"),
    ],
)
def test_bad_input_is_one_clear_message_and_exit_2(args, needle, tmp_path):
    result = _cli(*args, "--out", str(tmp_path)) if args[0] == "run" else _cli(*args)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert needle in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_misspelt_key_gets_a_suggestion(tmp_path):
    result = _cli("run", "paper-fig4", "--set", "plant.objet_mass=5", "--out", str(tmp_path))
    assert "did you mean 'object_mass'" in result.stderr


def test_bad_scenario_file_is_reported(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[plant]\nobject_mass = "five"\n')
    result = _cli("run", str(bad), "--out", str(tmp_path / "o"))
    assert result.returncode == 2 and "plant.object_mass = 'five'" in result.stderr


def test_diverging_run_stops_says_when_and_keeps_its_data(tmp_path):
    # Negative damping on z: the loop is unstable, the run must stop and still write.
    out = tmp_path / "div"
    result = _cli("run", "paper-fig4", "--controller", "pd", "--out", str(out), "--set",
                  "controller.kpd=[[1000, 100, 0, 0], [0, 0, 1000, -60]]")
    assert result.returncode == 1
    assert "diverged at t = " in result.stderr and "Traceback" not in result.stderr
    metrics = json.loads((out / "metrics.json").read_text())["pd"]
    assert metrics["status"] == "diverged"
    log = RunLog.load(out / "pd.npz")
    assert 10 < len(log.t) < 10_000
    assert log.t[-1] == pytest.approx(metrics["final_time_s"])
    assert metrics["ss_error_mm"] == [None, None]  # no steady window: null, not a guess


def test_check_prints_eq26_and_the_closed_loop_verdict():
    result = _cli("check", "paper-fig4")
    assert result.returncode == 0, result.stderr
    assert "eq26_l1_norm" in result.stdout and "241.2" in result.stdout
    assert "only a sufficient condition" in result.stdout
    assert "stable up to 20 ms" in result.stdout  # L1+PD delay margin (linear analysis)


def test_unknown_qp_solver_lists_the_available_ones(tmp_path):
    result = _cli("run", "paper-limits", "--controller", "l1pd@qp_force", "--set",
                  "controller.qp_solver=qpsolvers:nosuch", "--out", str(tmp_path))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "qpsolvers:nosuch" in result.stderr and "proxsuite" in result.stderr


def test_dotted_allocator_that_does_not_import_is_one_error(tmp_path):
    result = _cli("run", "paper-fig4", "--controller", "l1pd@nosuchpkg.mod:Alloc",
                  "--out", str(tmp_path))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "nosuchpkg.mod" in result.stderr


def test_class_that_is_not_an_allocator_is_one_error(tmp_path):
    # OrderedDict(effort_limit=..., solver=...) constructs, but has no allocate().
    result = _cli("run", "paper-fig4", "--controller", "l1pd@collections:OrderedDict",
                  "--out", str(tmp_path))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "does not satisfy the Allocator protocol" in result.stderr


def _installed(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """The installed ``l1wbc`` console script, run from ``cwd``."""
    return subprocess.run([str(Path(sys.executable).parent / "l1wbc"), *args],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.mark.parametrize(("override", "line"), [
    ("controller.kpd=[1,2]", "controller.kpd = [1, 2]: must be a matrix: a list of rows, each "
                             "a list of numbers (e.g. [[1.0, 2.0], [3.0, 4.0]]); its entry "
                             "[0] = 1 is not a row (a list)"),
    ('controller.kpd=[[1,2,3,4],[1,2,3,"a"]]', "controller.kpd[1][3] = 'a': must be a number"),
    ("controller.kpd=[[1.0]]", "controller.kpd = [[1.0]]: must be a 2 x 4 matrix (2 rows of 4 "
                               "numbers) on the interleaved error of axes ('x', 'z'); got "
                               "1 x 1"),
    ('plant.effort_limit=[100,"a"]', "plant.effort_limit[1] = 'a': must be a number"),
    ("controller.l1.a_m_block=[0,1]", "controller.l1.a_m_block = [0, 1]: must be a matrix"),
])
def test_a_wrong_shape_or_entry_is_named_exactly(override: str, line: str,
                                                 tmp_path: Path) -> None:
    result = _installed("check", "paper-fig4", "--set", override, cwd=tmp_path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1
    assert result.stderr.startswith(f"l1wbc: error: {line}"), result.stderr

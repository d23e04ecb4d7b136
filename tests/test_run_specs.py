"""The controllers a run actually simulates are checked as that run's input (issue
"Hardening": per-run specs, duplicates, sweep axes over list keys)."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import pytest

from scenarios import cli
from scenarios.sweep.axes import schema_leaf

ROOT = Path(__file__).resolve().parent.parent
SHORT = ["--set", "duration=0.02"]


@pytest.mark.parametrize("scenario, spec, says", [
    ("b1z1-reach", "l1pd@qp_force", "cannot balance the floating-base robot"),
    ("b1z1-reach", "pd@jt", "cannot balance the floating-base robot"),
    ("b1z1-walk", "l1pd@examples/custom_allocator.py:SmoothEffortAllocator",
     "must use 'qp_wbc' for a walking gait"),
])
def test_a_run_s_own_allocator_is_checked_against_the_robot(scenario: str, spec: str,
                                                            says: str, tmp_path: Path,
                                                            capsys, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)  # the plug-in path is relative to the repository
    out = tmp_path / "out"
    assert cli.main(["run", scenario, "--controller", spec, *SHORT, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--controller = {spec!r}: {says}" in err and "Traceback" not in err
    assert not out.exists()


def test_a_controller_named_twice_or_two_plugins_with_one_log_name_are_refused(
        tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert cli.main(["run", "paper-fig4", "--controller", "pd", "--controller", "pd",
                     *SHORT, "--out", str(out)]) == 2
    assert "'pd': is named twice" in capsys.readouterr().err
    specs = []
    for folder in ("a", "b"):  # the same plug-in file name in two folders
        (tmp_path / folder).mkdir()
        shutil.copy(ROOT / "examples" / "custom_allocator.py", tmp_path / folder)
        specs += ["--controller",
                  f"l1pd@{tmp_path / folder / 'custom_allocator.py'}:SmoothEffortAllocator"]
    assert cli.main(["run", "paper-fig4", *specs, *SHORT, "--out", str(out)]) == 2
    assert "would write its log l1pd@custom_allocator.py-SmoothEffortAllocator.npz over" \
        in capsys.readouterr().err
    assert not out.exists()


def test_a_sweep_with_a_controller_twice_is_refused_before_it_runs(tmp_path: Path,
                                                                  capsys) -> None:
    spec = tmp_path / "twice.toml"
    spec.write_text('base = "paper-fig4"\ncontrollers = ["pd", "pd"]\n[set]\n'
                    'duration = 0.02\n')
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--workers", "1", "--out", str(out),
                     "--no-progress"]) == 2
    assert "controllers[1] = 'pd': is named twice" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("key", ["command.delta", "disturbance.direction",
                                 "controller.l1.a_m_block", "gait.mpc.position_weight",
                                 "plant.effort_limit"])
def test_list_keys_are_list_axes(key: str) -> None:
    """A list-valued key (optional or not) is swept over lists, not over its elements."""
    assert schema_leaf(key, "axis[0].key") is list


def test_a_sweep_over_a_list_key_runs_each_list(tmp_path: Path) -> None:
    import pandas as pd

    spec = tmp_path / "deltas.toml"
    spec.write_text('base = "paper-fig4"\ncontrollers = ["pd"]\n[set]\nduration = 0.02\n'
                    '[[axis]]\nkey = "command.delta"\nvalues = [[0.1, 0.0], [0.2, 0.05]]\n')
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--workers", "1", "--out", str(out),
                     "--no-progress"]) == 0
    rows = pd.read_parquet(out / "results.parquet")
    # list values are stored as their JSON text (as plant.effort_limit's are)
    assert sorted(json.loads(v) for v in rows["command.delta"]) == [[0.1, 0.0], [0.2, 0.05]]
    assert set(rows["status"]) == {"ok"}


def test_qp_fallbacks_are_reported_as_a_warning_of_the_run(monkeypatch, caplog) -> None:
    """A run whose QP fails on some ticks still finishes (the fallback efforts are safe),
    but its metrics say so: how many ticks, when first, and why."""
    from scenarios.build import load_scenario
    from scenarios.metrics import compute_metrics
    from scenarios.runner import simulate
    from wbc.qp.fixed_base import QPForceAllocator
    from wbc.qp.solvers import ProxsuiteSolver, SolveResult

    # every tick through the Python backend (no limit binds: the shortcut would answer)
    monkeypatch.setattr(QPForceAllocator, "shortcuts", False)
    monkeypatch.setattr(QPForceAllocator, "compiled", False)
    real = ProxsuiteSolver.solve
    calls = {"n": 0}

    def sometimes_failing(self, qp):
        calls["n"] += 1
        result = real(self, qp)
        if calls["n"] % 4 == 0:  # every fourth tick: the backend says it did not converge
            return SolveResult(result.x, False, "PROXQP_MAX_ITER_REACHED", 1000,
                               result.solve_time_s, result.objective)
        return result

    monkeypatch.setattr(ProxsuiteSolver, "solve", sometimes_failing)
    with caplog.at_level(logging.DEBUG, logger="wbc"):
        log = simulate(load_scenario("paper-fig4", ["duration=0.04"]), "l1pd@qp_force")
    metrics = compute_metrics(log)
    assert log.status == "ok" and metrics["qp_failures"] == 10
    assert any("the QP failed on 10 of 40 control ticks (first at t = 0.003 s: "
               "PROXQP_MAX_ITER_REACHED)" in w for w in metrics["warnings"])
    # one warning for the run, not one per failed tick; the others at DEBUG level
    failed = [r for r in caplog.records if "QP failed" in r.getMessage()]
    assert [r.levelno for r in failed] == [logging.WARNING] + [logging.DEBUG] * 9


def test_a_run_that_stopped_gets_no_steady_window_warning() -> None:
    """The steady-state window is about a run that reached its end; a run that fell or
    diverged says so in its message, not in a warning about the window."""
    import dataclasses

    from scenarios.build import load_scenario
    from scenarios.metrics import compute_metrics
    from scenarios.runner import simulate

    log = simulate(load_scenario("paper-fig4", ["duration=0.05"]), "pd")
    assert any("window" in w for w in compute_metrics(log)["warnings"])
    stopped = dataclasses.replace(log, status="fell", message="pd fell at t = 0.049 s")
    assert not any("window" in w for w in compute_metrics(stopped)["warnings"])

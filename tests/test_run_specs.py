"""The controllers a run actually simulates are checked as that run's input (issue
"Hardening": per-run specs, duplicates, sweep axes over list keys)."""

from __future__ import annotations

import json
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

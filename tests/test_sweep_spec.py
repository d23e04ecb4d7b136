"""Sweep files: parsing, sampling, deterministic cases and bad input (no case runs here)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenarios.cli import main
from scenarios.schema import ScenarioError
from scenarios.sweep.axes import Axis, sample_points
from scenarios.sweep.spec import builtin_sweeps, load_sweep, parse_sweep

ROOT = Path(__file__).resolve().parents[1]


def _sweep(**extra) -> dict:
    raw = {"base": "paper-fig4", "controllers": ["pd"], "set": {"duration": 1.0},
           "axis": [{"key": "plant.object_mass", "values": [2.5, 5]}]}
    raw.update(extra)
    return raw


def test_builtin_sweeps_are_found_and_expand():
    assert {"paper-robustness", "paper-delay", "paper-noise"} <= set(builtin_sweeps())
    robustness = load_sweep("paper-robustness")
    assert robustness.controllers == ("pd", "l1pd")
    assert len(robustness.cases) == 8 * 7
    masses = {c.params["plant.object_mass"] for c in robustness.cases}
    assert min(masses) == 2.5 and max(masses) == 20.0
    assert all(c.scenario.disturbance.frequency == 1.0 for c in robustness.cases)
    delay = load_sweep("paper-delay")
    steps = sorted({c.params["faults.sensor_delay_steps"] for c in delay.cases})
    assert steps[0] == 0 and steps[-1] == 40 and all(isinstance(s, int) for s in steps)
    noise = load_sweep("paper-noise")
    assert {c.scenario.controller.l1.filter for c in noise.cases} == {"integrator",
                                                                       "second_order"}


def test_cases_are_deterministic_and_carry_overrides():
    raw = _sweep(axis=[{"key": "disturbance.amplitude", "start": 0, "stop": 30, "num": 4},
                       {"key": "controller.model_mass_error", "low": -0.2, "high": 0.2}],
                 sampling={"method": "lhs", "n": 5, "seed": 7})
    a, b = parse_sweep(raw), parse_sweep(raw)
    assert [(c.case_id, c.params) for c in a.cases] == [(c.case_id, c.params) for c in b.cases]
    assert a.digest == b.digest and len(a.cases) == 4 * 5
    assert len({c.case_id for c in a.cases}) == 20
    case = a.cases[5]
    assert case.scenario.duration == 1.0
    assert case.scenario.disturbance.amplitude == case.params["disturbance.amplitude"]
    other = parse_sweep({**raw, "sampling": {"method": "lhs", "n": 5, "seed": 8}})
    assert other.digest != a.digest


@pytest.mark.parametrize("method", ["lhs", "random"])
def test_sampling_is_reproducible_and_within_bounds(method):
    axes = (Axis("plant.object_mass", None, low=2.5, high=20.0),
            Axis("disturbance.amplitude", None, low=0.1, high=30.0, scale="log"),
            Axis("faults.sensor_delay_steps", None, low=0.0, high=40.0, kind=int))
    first = sample_points(axes, method, 50, seed=3)
    assert first == sample_points(axes, method, 50, seed=3)
    assert first != sample_points(axes, method, 50, seed=4)
    for a in axes:
        values = np.array([p[a.key] for p in first])
        assert values.min() >= a.low and values.max() <= a.high
    assert all(isinstance(p["faults.sensor_delay_steps"], int) for p in first)
    if method == "lhs":  # one sample in each of the n equal strata of every linear axis
        mass = np.array([p["plant.object_mass"] for p in first])
        strata = np.floor((mass - 2.5) / (17.5 / 50)).astype(int)
        assert sorted(np.minimum(strata, 49)) == list(range(50))


@pytest.mark.parametrize(
    ("change", "key", "needle"),
    [
        ({"axis": [{"key": "plant.objet_mass", "values": [1.0]}]}, "axis[0].key",
         "did you mean 'plant.object_mass'"),
        ({"axis": [{"key": "plant.object_mass", "start": 1, "stop": 5, "num": 0}]},
         "axis[0].num", "empty range"),
        ({"axis": [{"key": "plant.object_mass", "low": 5.0, "high": 5.0}],
          "sampling": {"n": 3}}, "axis[0].high", "empty range"),
        ({"axis": [{"key": "plant.object_mass", "values": []}]}, "axis[0].values", "empty"),
        ({"axis": [{"key": "plant.object_mass", "values": [1.0, "heavy"]}]},
         "axis[0].values[1] (plant.object_mass)", "must be a number"),
        ({"axis": [{"key": "faults.sensor_delay_steps", "start": 0, "stop": 3, "num": 3}]},
         "axis[0]", "non-integer"),
        ({"axis": [{"key": "plant.object_mass", "values": [-1.0]}]}, "plant.object_mass",
         "must be positive"),
        ({"axis": [{"key": "plant", "values": [1.0]}]}, "axis[0].key", "is a table"),
        ({"axis": [{"key": "plant.object_mass", "low": 1.0, "high": 2.0}]}, "sampling",
         "is required"),
        ({"controllers": ["pid"]}, "controllers[0]", "must be one of"),
        # What only building the run finds out, still before any case runs:
        ({"controllers": ["pd", "l1pd@bogus"]}, "controllers[1]", "unknown allocator"),
        ({"axis": [{"key": "controller.allocator", "values": ["jt", "no_such_mod:Alloc"]}]},
         "controller.allocator", "'no_such_mod' does not import"),
        ({"set": {"duration": 1.0, "plant.effort_limit": [100.0, 10.0]}},  # 5 kg needs 13
         "plant.effort_limit", "below the gravity load at rest at the start"),
        ({"controllers": ["l1pd"], "set": {"duration": 1.0,
                                           "controller.l1.a_m_block": [[0.0, 1.0], [1.0, 0.0]]}},
         "controller.l1.a_m_block", "must be Hurwitz"),
        ({"axes": []}, "axes", "did you mean 'axis'"),
    ])
def test_bad_sweeps_raise_one_clear_error(change, key, needle):
    with pytest.raises(ScenarioError) as info:
        parse_sweep(_sweep(**change))
    assert info.value.key == key
    assert needle in info.value.reason


def test_every_case_is_checked_not_only_the_base():
    # 2.5 kg holds with a 10 N m arm torque, 5 kg does not: the second case is the culprit.
    with pytest.raises(ScenarioError) as info:
        parse_sweep(_sweep(set={"duration": 1.0, "plant.effort_limit": [100.0, 10.0]}))
    assert "in the sweep case {'plant.object_mass': 5.0}" in info.value.reason
    assert parse_sweep(_sweep(set={"duration": 1.0, "plant.effort_limit": [100.0, 20.0]}))


def _write(tmp_path: Path, text: str, controllers: str = '["pd"]') -> Path:
    path = tmp_path / "s.toml"
    path.write_text(f'base = "paper-fig4"\ncontrollers = {controllers}\n[set]\nduration = 0.5\n'
                    + text)
    return path


@pytest.mark.parametrize(
    ("text", "extra", "needle"),
    [
        ('[[axis]]\nkey = "plant.no_such_key"\nvalues = [1.0]\n', [],
         "axis[0].key = 'plant.no_such_key': is not a scenario key"),
        ('[[axis]]\nkey = "plant.object_mass"\nstart = 1.0\nstop = 2.0\nnum = 0\n', [],
         "axis[0].num = 0: is an empty range"),
        ('[[axis]]\nkey = "plant.object_mass"\nvalues = [1.0]\n',
         ["--engine", "dask", "--scheduler", "tcp://127.0.0.1:9"],
         "--scheduler = 'tcp://127.0.0.1:9': cannot be reached within 5 s"),
    ])
def test_cli_bad_input_exits_2_with_one_message(tmp_path, capsys, text, extra, needle):
    out = tmp_path / "out"
    code = main(["sweep", str(_write(tmp_path, text)), "--out", str(out), *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.count("\n") == 0 and needle in err and err.startswith("l1wbc: error: ")
    assert not (out / "results.parquet").exists() and not (out / "parts").exists()


def test_cli_unknown_allocator_exits_2_before_any_case_runs(tmp_path, capsys):
    path = _write(tmp_path, '[[axis]]\nkey = "plant.object_mass"\nvalues = [2.5, 5.0]\n',
                  controllers='["pd", "l1pd@bogus"]')
    out = tmp_path / "out"
    code = main(["sweep", str(path), "--out", str(out), "--no-progress"])
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert code == 2 and err.count("\n") == 0 and "sweep " not in captured.out
    assert err.startswith("l1wbc: error: controllers[1] = 'l1pd@bogus': ")
    assert "unknown allocator" in err
    assert not out.exists()  # nothing prepared, nothing ran


def test_cli_bad_input_has_no_traceback(tmp_path):
    path = _write(tmp_path, '[[axis]]\nkey = "plant.objet_mass"\nvalues = [1.0]\n')
    result = subprocess.run([sys.executable, "-m", "scenarios", "sweep", str(path)],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert "did you mean 'plant.object_mass'" in result.stderr

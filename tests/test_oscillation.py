"""The steady window's limit-cycle test (scenarios.oscillation) on signals whose answer is
known: a sustained sinusoid is one, a decaying one, noise and a constant offset are not;
and a run of the UR5 past its margin (``--allow-unstable``) says so in its status."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from scenarios.oscillation import periodically_driven, steady_oscillation
from tests.cli_helpers import installed
from tests.test_sampled_loop import UR5, _arm

T = np.arange(2000) * 1e-3  # a 2 s steady window at 1 kHz


def _error(signal: np.ndarray) -> np.ndarray:
    return np.column_stack([0.002 + 1e-5 * np.sin(3.0 * T), signal, np.zeros_like(T)])


def test_a_sustained_sinusoid_is_a_limit_cycle() -> None:
    found = steady_oscillation(T, _error(0.003 * np.sin(2 * np.pi * 6.5 * T)))
    assert found is not None and found.sustained and found.axis == 1
    assert found.amplitude == pytest.approx(0.003, rel=0.02)
    assert found.frequency == pytest.approx(6.5, abs=0.5)


@pytest.mark.parametrize("signal", [
    0.003 * np.exp(-2.0 * T) * np.sin(2 * np.pi * 7.0 * T),      # a damped transient
    np.random.default_rng(3).normal(0.0, 0.002, T.size),         # noise
    0.0002 * np.sin(2 * np.pi * 7.0 * T),                         # too small to matter
    0.004 * np.exp(-0.7 * T) * np.cos(0.7 * T),                   # a slow transient settling
], ids=["decaying", "noise", "small", "slow-transient"])
def test_transients_noise_and_small_ripples_are_not(signal: np.ndarray) -> None:
    found = steady_oscillation(T, _error(signal))
    assert found is not None and not found.sustained


def test_periodic_drives_are_exempt() -> None:
    assert periodically_driven({"gait": {"kind": "trot"}})
    assert periodically_driven({"disturbance": {"amplitude": 5.0}})
    assert periodically_driven({"trunk": {"roll_amplitude_deg": 5.0, "frequency": 2.0}})
    assert periodically_driven({"gait": {"kind": "stand",  # a stand that starts a trot
                                         "switch": [{"time": 1.0, "kind": "trot"}]}})
    assert not periodically_driven({"gait": {"kind": "stand"}, "disturbance": {"amplitude": 0}})
    assert not periodically_driven({"trunk": {"roll_amplitude_deg": 5.0}})  # no frequency


def test_a_run_in_a_limit_cycle_says_so_in_its_status(tmp_path: Path) -> None:
    """The UR5 run anyway: status ``ok, limit cycle``, a warning with its 6-7 Hz, the
    oscillation's size in the metrics."""
    out = tmp_path / "out"
    result = installed("run", str(_arm(tmp_path, UR5)), "--out", str(out), "--allow-unstable",
                       cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())["l1pd"]
    assert metrics["status"] == "ok, limit cycle"
    assert metrics["steady_oscillation_mm"] > 5.0
    said = [w for w in metrics["warnings"] if "limit cycle" in w]
    assert len(said) == 1 and " Hz " in said[0]
    frequency = float(said[0].split(" Hz")[0].split()[-1])
    assert 5.0 < frequency < 8.0

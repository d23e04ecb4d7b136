"""The steady-state and settle metrics on constructed logs: what the columns measure."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios.log import RunLog
from scenarios.metrics import SETTLE_HOLD_S, compute_metrics


def log_with_error(duration: float, t_end: float, error_of_t) -> RunLog:
    """A planar log whose tool error along x is ``error_of_t(t)`` [m] (z is exact)."""
    t = np.arange(0.0, duration, 1e-3)
    r = np.zeros((len(t), 2))
    ee = np.zeros((len(t), 3))
    ee[:, 0] = [error_of_t(x) for x in t]
    arrays = {"t": t, "r": r, "ee": ee, "tau": np.zeros((len(t), 2)), "q": np.zeros((len(t), 2))}
    scenario = {"duration": duration, "command": {"t_end": t_end}, "plant": {"friction": 0.7}}
    return RunLog("pd", scenario, arrays, meta={"axes": ["x", "z"]})


def test_steady_state_is_the_mean_error_over_the_last_two_seconds() -> None:
    metrics = compute_metrics(log_with_error(10.0, 3.0, lambda t: 0.004 if t >= 8.0 else 0.1))
    assert metrics["ss_error_mm"] == pytest.approx([4.0, 0.0], abs=1e-9)
    assert metrics["warnings"] == []


def test_a_window_that_starts_before_the_command_ends_gives_no_steady_state() -> None:
    metrics = compute_metrics(log_with_error(0.5, 3.0, lambda t: 0.001))
    assert all(np.isnan(x) for x in metrics["ss_error_mm"])
    assert np.isnan(metrics["ss_error_norm_mm"])
    assert "starts before the command ends at 3 s" in metrics["warnings"][0]


def test_settle_time_is_counted_from_the_end_of_the_ramp() -> None:
    # leaves the 5 mm band for the last time at 5.2 s; the ramp ends at 3 s
    metrics = compute_metrics(log_with_error(10.0, 3.0, lambda t: 0.02 if t < 5.2 else 0.001))
    assert metrics["settle_time_s"] == pytest.approx(2.2, abs=2e-3)


def test_a_settle_too_close_to_the_end_is_not_a_settle_time() -> None:
    late = 8.0 - SETTLE_HOLD_S / 2  # inside the band for less than the hold before the end
    metrics = compute_metrics(log_with_error(8.0, 3.5, lambda t: 0.02 if t < late else 0.0))
    assert metrics["settle_time_s"] is None
    assert any("less than 1 s before the end" in w for w in metrics["warnings"])


def test_an_actuator_on_its_limit_through_the_steady_window_is_reported() -> None:
    """The second actuator sits on its 10 N m limit from t = 7 s, through all of the
    steady window [8, 10] s: a warning names it; at 98 % of the limit, none."""
    def log(level: float) -> RunLog:
        run = log_with_error(10.0, 3.0, lambda t: 0.01)
        tau = run.tau.copy()
        tau[run.t >= 7.0, 1] = -level * 10.0
        arrays = {name: getattr(run, name) for name in ("t", "r", "ee", "q")}
        return RunLog("l1pd", run.scenario, {**arrays, "tau": tau},
                      meta={"axes": ["x", "z"], "effort_limit": [50.0, 10.0],
                            "actuators": ["base", "elbow"]})
    saturated = compute_metrics(log(1.0))
    assert saturated["steady_saturation"] == pytest.approx(1.0)
    said = [w for w in saturated["warnings"] if "on its effort limit" in w]
    assert len(said) == 1 and said[0].startswith("elbow is on its effort limit (10) on 100 %")
    below = compute_metrics(log(0.98))
    assert below["steady_saturation"] == 0.0 and below["warnings"] == []
    assert compute_metrics(log_with_error(10.0, 3.0, lambda t: 0.0))["steady_saturation"] \
        is None  # no limits given

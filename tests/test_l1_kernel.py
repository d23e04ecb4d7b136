"""The compiled L1 step (``l1/native/``) against the numpy reference, step by step."""

from __future__ import annotations

import numpy as np
import pytest

from l1 import paper_design
from l1.controller import L1AdaptiveController
from l1.design import cartesian_design
from robots.extension import extension

pytestmark = pytest.mark.skipif(
    extension() is None or not hasattr(extension(), "L1Kernel"),
    reason="the extension (with its L1 kernel) is not active")


def _pair(design):
    compiled = L1AdaptiveController(design)
    L1AdaptiveController.compiled = False
    try:
        reference = L1AdaptiveController(design)
    finally:
        L1AdaptiveController.compiled = True
    assert compiled._kernel is not None and reference._kernel is None
    return compiled, reference


@pytest.mark.parametrize("design", [
    paper_design(),
    paper_design(3.0, use_eta2m=False, adaptation_period=0.005),
    cartesian_design([20.0, 1.5, 2.5], axes=3, k=30.0, adaptation_period=0.01),
], ids=["paper", "paper-no-eta2m", "trunk-3-axis"])
def test_compiled_step_equals_numpy_over_a_saturating_run(design):
    """4000 steps of an excited loop whose applied input differs from the command (a
    saturating actuator) on every other step: u, sigma, the prediction error, the
    predictor's and the filter's states agree to 1e-12 of their scale at every step."""
    compiled, reference = _pair(design)
    rng = np.random.default_rng(7)
    n = design.n
    x0 = rng.normal(size=n)
    compiled.reset(x0)
    reference.reset(x0)
    drive_dim = reference._bf.shape[1] - n
    for k in range(4000):
        x = x0 + 0.1 * np.sin(0.01 * k + np.arange(n)) + 1e-3 * rng.normal(size=n)
        drive = 5.0 * np.cos(0.003 * k + np.arange(drive_dim))
        a, b = compiled.compute(x, drive), reference.compute(x, drive)
        for name in ("u", "sigma", "prediction_error"):
            left, right = getattr(a, name), getattr(b, name)
            scale = 1.0 + np.abs(right).max()
            assert np.abs(left - right).max() <= 1e-12 * scale, (k, name)
        assert not a.sigma.flags.writeable
        applied = np.clip(b.u, -2.0, 2.0) if k % 2 else None
        compiled.commit(applied)
        reference.commit(applied)
    for name in ("x_hat", "filter_state", "sigma"):
        left, right = getattr(compiled, name), getattr(reference, name)
        assert np.abs(left - right).max() <= 1e-12 * (1.0 + np.abs(right).max()), name
    assert np.abs(reference.sigma).max() > 1e-3  # (the estimates did move)


def test_commit_before_compute_is_refused_on_both_paths():
    for ctrl in _pair(paper_design()):
        with pytest.raises(RuntimeError, match="before compute"):
            ctrl.commit()
        ctrl.compute(np.zeros(4), np.zeros(2))
        ctrl.commit()
        with pytest.raises(RuntimeError, match="before compute"):
            ctrl.commit()


def test_reset_restarts_both_paths_alike():
    compiled, reference = _pair(paper_design())
    for ctrl in (compiled, reference):
        for _ in range(25):
            ctrl.compute(np.ones(4), np.ones(2))
            ctrl.commit()
        ctrl.reset(np.full(4, 0.5))
    for name in ("x_hat", "filter_state", "sigma"):
        np.testing.assert_array_equal(getattr(compiled, name), getattr(reference, name))
    np.testing.assert_array_equal(compiled.x_hat, 0.5)

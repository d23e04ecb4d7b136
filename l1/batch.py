"""B L1 adaptive controllers stepped together: :class:`L1AdaptiveController` as arrays.

Each case keeps its own design (its own A_m, filter, adaptation gain and period); the
designs must share their sizes (n states, m inputs, filter order). The step is the one of
:mod:`l1.controller`, line for line, with every matrix-vector product batched over the
leading case axis::

    sigma_b  = Gamma_b (Xhat_b - X_b)                    when k % (T_s / dt)_b == 0
    u_b      = C_f,b xf_b + D_f,b [sigma_b; drive_b]
    xf_b    <- A_f,b xf_b + B_f,b [sigma_b; drive_b]
    Xhat_b  <- A_d,b Xhat_b + (B_d,b[:, :m] omega0_b) u_applied,b + B_d,b sigma_b

A test steps it against B independent :class:`~l1.controller.L1AdaptiveController`\\ s.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from l1.design import L1Design


def _stack(matrices: Sequence[np.ndarray]) -> np.ndarray:
    return np.stack([np.asarray(m, float) for m in matrices])


def batched_dot(matrices: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """(B, r, c) x (B, c) -> (B, r): one matrix-vector product per case."""
    return np.einsum("bij,bj->bi", matrices, vectors)


class L1Batch:
    """Predictor, piecewise-constant adaptation and filter of B :class:`L1Design`\\ s."""

    def __init__(self, designs: Sequence[L1Design]) -> None:
        shapes = {(d.n, d.m, np.asarray(d.control_law_discrete.A).shape) for d in designs}
        if len(shapes) != 1:
            raise ValueError(f"designs of one batch must share n, m and the filter order, "
                             f"got {sorted(shapes)}")
        self.designs = list(designs)
        self.size, self.n = len(designs), designs[0].n
        laws = [d.control_law_discrete for d in designs]
        self._af, self._bf = _stack([law.A for law in laws]), _stack([law.B for law in laws])
        self._cf, self._df = _stack([law.C for law in laws]), _stack([law.D for law in laws])
        self._ad = _stack([d.predictor_discrete[0] for d in designs])
        self._bd = _stack([d.predictor_discrete[1] for d in designs])
        self._bd_applied = _stack([d.predictor_discrete[1][:, :d.m] @ d.omega0
                                   for d in designs])
        self._gamma = _stack([d.adaptation_gain for d in designs])
        self._every = np.array([d.steps_per_adaptation for d in designs])
        self.reset(np.zeros((self.size, self.n)))

    def reset(self, x0: np.ndarray) -> None:
        """Start from rest: Xhat = X0 (B, n), sigma = 0, filter states 0."""
        self.x_hat = np.array(x0, float)
        self.sigma = np.zeros((self.size, self.n))
        self._sigma_input = np.zeros((self.size, self.n))
        self.filter_state = np.zeros((self.size, self._af.shape[1]))
        self._inputs = np.zeros((self.size, self._bf.shape[2]))
        self._k = 0

    def compute(self, x: np.ndarray, drive: np.ndarray) -> np.ndarray:
        """Adapt the cases that are due and return the commands u (B, m)."""
        due = self._k % self._every == 0
        if due.any():
            fresh = batched_dot(self._gamma, self.x_hat - x)
            self.sigma = np.where(due[:, None], fresh, self.sigma)
            self._sigma_input = batched_dot(self._bd, self.sigma)
        self._inputs[:, :self.n], self._inputs[:, self.n:] = self.sigma, drive
        return batched_dot(self._cf, self.filter_state) + batched_dot(self._df, self._inputs)

    def commit(self, applied: np.ndarray) -> None:
        """Advance predictors and filters with the inputs that reached the plants (B, m)."""
        self.filter_state = (batched_dot(self._af, self.filter_state)
                             + batched_dot(self._bf, self._inputs))
        self.x_hat = (batched_dot(self._ad, self.x_hat) + batched_dot(self._bd_applied, applied)
                      + self._sigma_input)
        self._k += 1

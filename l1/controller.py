"""The discrete-time L1 adaptive controller that runs at the control rate.

One control step, in order (at t_k = k dt, with X_k measured):

1. every ``T_s / dt`` steps: sigma = Gamma (Xhat_k - X_k), then held constant;
2. u_k = C_f xf_k + D_f [sigma1; sigma2; drive_k]  (the filter output);
3. the caller applies u_k, possibly saturated, and reports what it applied;
4. xf_{k+1} = A_f xf_k + B_f [sigma; drive_k],
   Xhat_{k+1} = A_d Xhat_k + B_d [omega0 u_applied + sigma1; sigma2].

Feeding the applied input to the predictor (step 4) keeps the estimates sigma equal to
the true uncertainty when an actuator limit binds (fed the command instead, sigma would
absorb the saturation deficit and the loop would wind up); the filter is a stable
low-pass of (sigma, drive), so its state stays bounded whatever the actuators do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from l1.design import L1Design
from robots.extension import extension


@dataclass(slots=True)
class L1Step:
    """What one control step computed.

    Built every control tick, so a plain slotted dataclass (a frozen one costs about a
    microsecond more per construction): treat it as read-only.

    Attributes:
        u: the filter's input command (for a Cartesian design: force [N], world frame).
        sigma: current [sigma1; sigma2] estimates (matched then unmatched), read-only.
        prediction_error: Xhat - X at this step, in the state's units.
    """

    u: np.ndarray
    sigma: np.ndarray
    prediction_error: np.ndarray


class L1AdaptiveController:
    """State predictor, piecewise-constant adaptation and filter of one :class:`L1Design`.

    Where the extension is active (:func:`robots.extension.extension`) the step runs
    compiled (``l1/native/``: the same operations, its state held there; the two agree to
    rounding, ``tests/test_l1_kernel.py``); :attr:`compiled` False keeps numpy.
    """

    compiled = True
    """Step with the extension's ``L1Kernel`` where it is active (False: numpy)."""

    def __init__(self, design: L1Design) -> None:
        self.design = design
        self._ad, self._bd = design.predictor_discrete
        law = design.control_law_discrete
        self._af, self._bf, self._cf, self._df = (np.asarray(law.A), np.asarray(law.B),
                                                  np.asarray(law.C), np.asarray(law.D))
        self._gamma = design.adaptation_gain
        self._omega0 = design.omega0
        self._steps_per_adaptation = design.steps_per_adaptation
        self._n = design.n
        m = self._m = design.m
        # B_d [omega0 u + sigma1; sigma2] = (B_d[:, :m] omega0) u + B_d sigma: folded once
        self._bd_applied = self._bd[:, :m] @ self._omega0
        module = extension() if self.compiled else None
        kernel = getattr(module, "L1Kernel", None)
        f = np.ascontiguousarray
        self._kernel = None if kernel is None else kernel(
            f(self._ad, float), f(self._bd, float), f(self._bd_applied, float),
            f(self._af, float), f(self._bf, float), f(self._cf, float), f(self._df, float),
            f(self._gamma, float), int(self._steps_per_adaptation))
        """The compiled step, or None (numpy)."""
        self.reset(np.zeros(design.n))

    @property
    def x_hat(self) -> np.ndarray:
        """The predictor's state Xhat (n,) (a copy on the compiled path)."""
        return self._kernel.x_hat if self._kernel is not None else self._x_hat

    @property
    def filter_state(self) -> np.ndarray:
        """The filter's state xf (a copy on the compiled path)."""
        return self._kernel.filter_state if self._kernel is not None else self._filter_state

    @property
    def sigma(self) -> np.ndarray:
        """The current estimates [sigma1; sigma2] (n,)."""
        return self._kernel.sigma if self._kernel is not None else self._sigma

    def reset(self, x0: np.ndarray) -> None:
        """Start from rest: Xhat = X0, sigma = 0, filter state 0."""
        x0 = np.asarray(x0, float)
        if self._kernel is not None:
            self._kernel.reset(np.ascontiguousarray(x0))
            return
        self._x_hat = x0.copy()
        self._sigma = np.zeros(self.design.n)
        self._sigma_input = np.zeros(self.design.n)  # B_d sigma, updated with sigma
        self._inputs = np.zeros(self._bf.shape[1])  # [sigma; drive], the filter's input
        self._filter_state = np.zeros(self._af.shape[0])
        self._k = 0
        self._pending: tuple[np.ndarray, np.ndarray] | None = None

    def loop_state(self) -> np.ndarray:
        """[Xhat; xf]: what the loop carries from one adaptation period into the next
        (sigma is recomputed at each period's first step from Xhat - X, and B_d sigma with
        it), read at a period's start."""
        return np.concatenate([self.x_hat, self.filter_state])

    def set_loop_state(self, state: np.ndarray) -> None:
        """Start an adaptation period from ``state`` = [Xhat; xf] (:meth:`loop_state`): the
        next :meth:`compute` adapts."""
        state = np.asarray(state, float)
        n, order = self._n, self._af.shape[0]
        if state.shape != (n + order,):
            raise ValueError(f"loop state needs {n + order} entries, got {state.shape}")
        if self._kernel is not None:
            self._kernel.set_state(np.ascontiguousarray(state[:n]),
                                   np.ascontiguousarray(state[n:]))
            return
        self._x_hat, self._filter_state = state[:n].copy(), state[n:].copy()
        self._k = 0
        self._pending = None

    def compute(self, x: np.ndarray, drive: np.ndarray) -> L1Step:
        """Steps 1-2: adapt (when due) and return the command for measured state ``x``."""
        if self._kernel is not None:
            out = self._kernel.compute(x, drive)
            m, n = self._m, self._n
            sigma = out[m:m + n]
            sigma.setflags(write=False)
            return L1Step(u=out[:m], sigma=sigma, prediction_error=out[m + n:])
        error = self._x_hat - x
        if self._k % self._steps_per_adaptation == 0:
            self._sigma = self._gamma.dot(error)
            self._sigma.setflags(write=False)  # shared with the L1Step, never updated in place
            self._sigma_input = self._bd.dot(self._sigma)
        inputs = self._inputs
        inputs[:self._n], inputs[self._n:] = self._sigma, drive
        u = self._cf.dot(self._filter_state) + self._df.dot(inputs)
        self._pending = (u, inputs)
        return L1Step(u=u, sigma=self._sigma, prediction_error=error)

    def commit(self, u_applied: np.ndarray | None = None) -> None:
        """Step 4: advance predictor and filter with the input actually applied."""
        if self._kernel is not None:  # (it refuses a commit without a compute, as below)
            self._kernel.commit(None if u_applied is None
                                else np.ascontiguousarray(u_applied, dtype=float))
            return
        if self._pending is None:
            raise RuntimeError("commit() called before compute()")
        u, inputs = self._pending
        applied = u if u_applied is None else np.asarray(u_applied, float)
        self._filter_state = self._af.dot(self._filter_state) + self._bf.dot(inputs)
        self._x_hat = (self._ad.dot(self._x_hat) + self._bd_applied.dot(applied)
                       + self._sigma_input)
        self._k += 1
        self._pending = None

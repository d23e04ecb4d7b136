"""A sustained oscillation of the tool error through a run's steady window (a limit cycle).

A loop past its stability margin does not settle: its error grows until an actuator or a
nonlinearity bounds it, and then cycles. The steady window (the last 2 s of a run) shows
it as an error that oscillates at one frequency without decaying. Three tests, all on the
task axis whose error swings most, with the window's mean removed:

* amplitude: half the 2-98 % range at least :data:`AMPLITUDE_M`;
* no decay: the second half's RMS at least :data:`NO_DECAY` times the first half's;
* one frequency: the largest peak of the Hann-windowed power spectrum at
  :data:`MIN_CYCLES` or more cycles per window (with its two neighbouring bins) holds at
  least :data:`CONCENTRATION` of the power.

Noise spreads its power and a lightly damped transient decays, so neither is reported; a
slow transient still settling (a drift across the window, whose two halves about the mean
look alike) has its power below :data:`MIN_CYCLES` cycles and is not either.
Runs driven periodically (a walking gait, a sinusoidal push, a swaying trunk) oscillate by
design and are not tested.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenarios.schema import from_dict
from wbc.legged.gait_plan import GaitPlan
from wbc.legged.trunk import TrunkSway

AMPLITUDE_M = 5e-4
"""Smallest half peak-to-peak of the tool error reported as an oscillation [m]."""
NO_DECAY = 0.7
"""Second-half RMS / first-half RMS at or above which an oscillation has not decayed [-]."""
CONCENTRATION = 0.5
"""Share of the detrended error's power in its one spectral peak [-]."""
MIN_CYCLES = 3
"""Fewest cycles in the window for an oscillation to count (1.5 Hz in the 2 s window):
slower, a limit cycle cannot be told from a transient still settling."""


@dataclass(frozen=True)
class Oscillation:
    """The tool error's oscillation through the steady window.

    Attributes:
        axis: index of the task axis whose error swings most.
        amplitude: half its 2-98 % range [m].
        frequency: its spectral peak [Hz].
        decay: second-half RMS over first-half RMS [-].
        concentration: the peak's share of the power [-].
    """

    axis: int
    amplitude: float
    frequency: float
    decay: float
    concentration: float

    @property
    def sustained(self) -> bool:
        """Whether this is a limit cycle: large, not decaying, at one frequency."""
        return (self.amplitude >= AMPLITUDE_M and self.decay >= NO_DECAY
                and self.concentration >= CONCENTRATION)


def periodically_driven(scenario: dict) -> bool:
    """Whether the scenario (its dict) drives the robot periodically on purpose: a gait
    that steps (:attr:`GaitPlan.walking`, gait switches included), a sinusoidal push, or
    a trunk sway that moves (:attr:`TrunkSway.still` false)."""
    gait = from_dict(GaitPlan, scenario.get("gait", {}) or {}, "gait")
    sway = from_dict(TrunkSway, scenario.get("trunk", {}) or {}, "trunk")
    push = scenario.get("disturbance", {}) or {}
    return gait.walking or float(push.get("amplitude", 0.0)) != 0.0 or not sway.still


def steady_oscillation(t: np.ndarray, error: np.ndarray) -> Oscillation | None:
    """The oscillation of ``error`` (samples, axes) [m] at times ``t`` [s] (the steady
    window's), or None with fewer than 16 samples."""
    if len(t) < 16:
        return None
    e = error - error.mean(axis=0)
    swing = 0.5 * (np.percentile(e, 98, axis=0) - np.percentile(e, 2, axis=0))
    axis = int(np.argmax(swing))
    x = e[:, axis]
    half = len(x) // 2
    first, second = np.sqrt(np.mean(x[:half] ** 2)), np.sqrt(np.mean(x[half:] ** 2))
    decay = float(second / first) if first > 0.0 else 0.0
    power = np.abs(np.fft.rfft(x * np.hanning(len(x)))) ** 2
    power[0] = 0.0
    total = float(power.sum())
    peak = MIN_CYCLES + int(np.argmax(power[MIN_CYCLES:]))
    share = float(power[max(peak - 1, 0):peak + 2].sum() / total) if total > 0.0 else 0.0
    dt = float(np.median(np.diff(t)))
    return Oscillation(axis, float(swing[axis]), peak / (len(x) * dt), decay, share)

"""Task-space controllers: measured task state + reference -> Cartesian force command.

The task state is interleaved per axis, X = [p_1, v_1, p_2, v_2, ...] (m, m/s, world
frame), and so is the PD reference r_PD = [r_1, rdot_1, r_2, rdot_2, ...] (paper eq. 21).
Forces are world-frame forces at the end effector [N]; an :class:`~wbc.allocation.Allocator`
turns them into joint efforts.

Controllers here:

* :class:`CartesianPD` -- paper eq. (4), F = K_PD (r_PD - X);
* :class:`L1Cartesian` -- the L1 adaptive law with one of three drive terms:
  ``"kg"`` (L1 alone, drive = K_g r, eq. 14), ``"pd"`` (L1 + Cartesian PD, drive =
  K_PD (r_PD - X), eq. 23) or ``"pd+kg"`` (both; removes the residual offset that
  A_m's own stiffness leaves with ``"pd"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from l1.controller import L1AdaptiveController
from l1.design import L1Design
from robots.kinematics import interleave

DRIVES = ("kg", "pd", "pd+kg")


def per_axis_pd(kp: float, kd: float, scale: np.ndarray | float = 1.0, axes: int | None = None
                ) -> np.ndarray:
    """K_PD (k, 2k) of a decoupled PD on the interleaved state: row i is
    ``scale_i * [kp, kd]`` at columns (2i, 2i + 1).

    Args:
        kp, kd: per-axis gains [N/m, N s/m] (or [1/s^2, 1/s] when ``scale`` is a mass).
        scale: one factor per axis (e.g. the axis' mass or inertia [kg, kg m^2]), or one
            for all.
        axes: k, needed when ``scale`` is a scalar.
    """
    scale = np.asarray(scale, float)
    if scale.ndim == 0 and axes is None:
        raise ValueError("per_axis_pd needs the number of axes when scale is one number")
    if axes is not None and axes < 1:
        raise ValueError(f"per_axis_pd needs at least one axis, got axes={axes!r}")
    scale = np.broadcast_to(scale, (axes,) if axes is not None else scale.shape)
    return np.kron(np.diag(scale), [[kp, kd]])


@dataclass(slots=True)
class Reference:
    """The commanded end-effector motion at one instant.

    Built every control tick, so a plain slotted dataclass (a frozen one costs about a
    microsecond more per construction): treat it as read-only.

    Attributes:
        position: r, commanded position per task axis [m], world frame.
        velocity: rdot, commanded velocity per task axis [m/s].
        pd: r_PD = [r_1, rdot_1, r_2, rdot_2, ...]; interleaved from ``position`` and
            ``velocity`` when not given (a caller that already holds it passes it).
    """

    position: np.ndarray
    velocity: np.ndarray
    pd: np.ndarray = None  # type: ignore[assignment]  # filled in __post_init__

    def __post_init__(self) -> None:
        if self.pd is None:
            self.pd = interleave(self.position, self.velocity)


@dataclass(slots=True)
class TaskCommand:
    """Output of a task-space controller at one step.

    Built every control tick, so a plain slotted dataclass (a frozen one costs about a
    microsecond more per construction): treat it as read-only.

    Attributes:
        force: commanded end-effector force [N], world frame.
        sigma: adaptive estimates [sigma1; sigma2] (empty for non-adaptive laws).
    """

    force: np.ndarray
    sigma: np.ndarray = field(default_factory=lambda: _NO_ESTIMATES)


_NO_ESTIMATES = np.zeros(0)
_NO_ESTIMATES.setflags(write=False)


@runtime_checkable
class TaskSpaceController(Protocol):
    """A controller that produces a task-space force each control step."""

    def reset(self, x0: np.ndarray) -> None:
        """Start a run from measured task state ``x0``."""
        ...

    def command(self, x: np.ndarray, reference: Reference) -> TaskCommand:
        """Force command for measured state ``x`` and ``reference``."""
        ...

    def observe_applied(self, applied_force: np.ndarray) -> None:
        """Told, after allocation, which task force the applied efforts realize."""
        ...


class CartesianPD:
    """F = K_PD (r_PD - X) (paper eq. 4).

    Args:
        k_pd: gain matrix (k, 2k) acting on the interleaved error [N/m, N s/m].
    """

    def __init__(self, k_pd: np.ndarray) -> None:
        self.k_pd = np.atleast_2d(np.asarray(k_pd, float))

    def reset(self, x0: np.ndarray) -> None:
        """Stateless: nothing to reset."""

    def command(self, x: np.ndarray, reference: Reference) -> TaskCommand:
        """The PD force."""
        return TaskCommand(force=self.k_pd.dot(reference.pd - x))

    def observe_applied(self, applied_force: np.ndarray) -> None:
        """Stateless: saturation has nothing to wind up."""


class L1Cartesian:
    """The L1 adaptive controller on the Cartesian task, with a chosen drive term.

    Args:
        design: the L1 design (its input u is the end-effector force [N]).
        k_pd: PD gains (k, 2k), used by the ``"pd"`` and ``"pd+kg"`` drives.
        drive: one of ``"kg"``, ``"pd"``, ``"pd+kg"``.
    """

    def __init__(self, design: L1Design, k_pd: np.ndarray, drive: str = "pd") -> None:
        if drive not in DRIVES:
            raise ValueError(f"drive must be one of {DRIVES}, got {drive!r}")
        self.design = design
        self.k_pd = np.atleast_2d(np.asarray(k_pd, float))
        self.drive = drive
        self.l1 = L1AdaptiveController(design)
        self._k_g = design.k_g

    def reset(self, x0: np.ndarray) -> None:
        """Predictor starts at the measured state, estimates and filter at zero."""
        self.l1.reset(x0)

    def drive_term(self, x: np.ndarray, reference: Reference) -> np.ndarray:
        """The drive signal entering eta (eq. 14 / eq. 23)."""
        if self.drive == "pd":
            return self.k_pd.dot(reference.pd - x)
        out = self._k_g.dot(reference.position)
        if self.drive == "pd+kg":
            out = self.k_pd.dot(reference.pd - x) + out
        return out

    def command(self, x: np.ndarray, reference: Reference) -> TaskCommand:
        """Adapt when due and return the filtered force."""
        step = self.l1.compute(x, self.drive_term(x, reference))
        return TaskCommand(force=step.u, sigma=step.sigma)

    def observe_applied(self, applied_force: np.ndarray) -> None:
        """Advance the predictor and the filter with the force that reached the plant."""
        self.l1.commit(applied_force)

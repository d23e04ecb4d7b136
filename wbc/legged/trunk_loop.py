"""The L1 adaptive loop on a legged robot's trunk task (height, roll, pitch).

The trunk task state is X = [z, zdot, roll, roll rate, pitch, pitch rate] (world height
[m, m/s]; roll and pitch of the trunk [rad, rad/s]), tracked against the trunk reference of
``qp_wbc``. Its input is the wrench along those axes [N, N m, N m] beyond what the
controller's model already supports: the whole-body QP's dynamics carry the model's own
weight, so the loop sees only what the model misses (an unknown load, a wrong mass) as
its matched uncertainty.

The loop is the general :class:`~wbc.task_space.L1Cartesian` with the ``pd`` drive on a
:func:`~l1.design.cartesian_design` whose "masses" are the composite inertias of the
controller's model along the three axes (its total mass, and its roll and pitch inertias
about the trunk at the start pose): the same piecewise-constant law as the tool's loop,
with its own design. Its wrench becomes the trunk rows of the QP's acceleration reference,
a = u / m_hat (+ the reference's feed-forward); after the solve, the loop is told the wrench
the solution's trunk accelerations realize (no wind-up when a friction cone or an effort
limit binds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from l1.design import cartesian_design
from wbc.task_space import L1Cartesian, Reference, per_axis_pd

AXES = ("z", "roll", "pitch")


@dataclass(frozen=True)
class TrunkLoopGains:
    """``[controller.trunk]``: the trunk task's L1 loop (used by L1 controllers with
    ``qp_wbc`` on a legged robot when ``adaptive`` is true).

    Attributes:
        adaptive: run the L1 loop on the trunk (false: the trunk PD of ``qp_wbc``).
        k: filter gain K = k I of the loop [1/s].
        adaptation_period: T_s [s] (a multiple of the control period).
        a_m_block: per-axis 2 x 2 block of A_m [1/s^2, 1/s].
    """

    adaptive: bool = False
    k: float = 50.0
    adaptation_period: float = 0.01
    a_m_block: list[list[float]] | None = None


class TrunkL1:
    """The trunk task's L1 loop (see the module docstring).

    Args:
        inertia: m_hat per axis (z, roll, pitch) [kg, kg m^2, kg m^2].
        kp, kd: the trunk PD of ``qp_wbc`` [1/s^2, 1/s]; the drive is m_hat (kp e + kd edot).
        gains: the loop's K, T_s and A_m.
        control_period: dt [s].
    """

    def __init__(self, inertia: np.ndarray, kp: float, kd: float, gains: TrunkLoopGains,
                 control_period: float) -> None:
        self.inertia = np.asarray(inertia, float)
        block = None if gains.a_m_block is None else np.asarray(gains.a_m_block, float)
        self.design = cartesian_design(self.inertia, axes=3, a_m_block=block, k=gains.k,
                                       adaptation_period=gains.adaptation_period,
                                       control_period=control_period)
        self.controller = L1Cartesian(self.design, per_axis_pd(kp, kd, self.inertia),
                                      drive="pd")
        self.wrench = np.zeros(3)
        """The latest wrench command [N, N m, N m]."""
        self.sigma = np.zeros(self.design.n)
        self._started = False

    def acceleration(self, state: np.ndarray, reference: Reference) -> np.ndarray:
        """Commanded trunk accelerations (z, roll, pitch) [m/s^2, rad/s^2], without the
        reference's feed-forward, for the measured trunk ``state`` (6,)."""
        if not self._started:
            self.controller.reset(state)
            self._started = True
        command = self.controller.command(state, reference)
        self.wrench, self.sigma = command.force, command.sigma
        return command.force / self.inertia

    def observe(self, realized_acceleration: np.ndarray) -> None:
        """Tell the loop which accelerations (z, roll, pitch) the solution realizes."""
        self.controller.observe_applied(self.inertia * realized_acceleration)

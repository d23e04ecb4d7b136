"""One extra task in ``qp_wbc``: keep the tool level while it reaches (a tray, a cup).

Adding a task to the whole-body QP is one class and one call::

    allocator = build.allocator(scenario)          # a WholeBodyAllocator (qp_wbc)
    allocator.add_task("level", LevelToolTask(), weight=0.1)

:class:`LevelToolTask` follows :class:`wbc.wholebody.WholeBodyTask`: ``dim``, ``bind(form)``
(size the buffers for the formulation's layout, called again when a contact is added) and
``residual(ctx) -> (A, b)``. It asks the tool frame for the angular acceleration of a PD
towards its orientation at the first tick, in world axes [rad/s^2]::

    J_w a + Jdot_w v = kp log(R_ref R^T) - kd omega

(J_w: the angular rows of the tool frame's LOCAL_WORLD_ALIGNED Jacobian). Its target is its
own (``reference``, set at the first tick), read by nobody else. The consistent reference
of ``qp_wbc`` does not know this task, so the ticks it shapes are solved by the KKT
shortcut or the QP (``metrics.json``'s ``qp_paths`` shows which).

Measured on ``b1z1-reach`` (2 s, l1pd, ``tests/test_wholebody_api.py``): the tool's largest
tilt goes from 0.128 to 0.007 rad; its RMS position error from 1.7 to 4.7 mm at weight 1,
the price of asking the wrist for two things at once (lower the weight to trade back).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


class LevelToolTask:
    """Hold the tool frame's world orientation (3 rows, [rad/s^2]).

    Args:
        kp, kd: orientation PD gains [1/s^2, 1/s].
        frame: the frame to hold (default: the robot's tool frame).
    """

    def __init__(self, kp: float = 100.0, kd: float = 20.0, frame: str | None = None) -> None:
        self.name, self.weight, self.dim = "level", 1.0, 3
        self.kp, self.kd, self.frame = float(kp), float(kd), frame
        self.reference: np.ndarray | None = None
        """The orientation held (world_R_tool), taken at the first tick."""

    def bind(self, form) -> None:
        """Buffers for ``form.layout`` (x = [a; f])."""
        self._acc = form.layout.slice("a")
        self._a = np.zeros((3, form.layout.size))
        self._b = np.zeros(3)
        if self.frame is None:
            self.frame = form.robot.ee_frame

    def residual(self, ctx) -> tuple[np.ndarray, np.ndarray]:
        """A = J_w on the accelerations, b = the PD's angular acceleration - Jdot_w v."""
        kin = ctx.kin
        rotation = kin.rotation(self.frame)
        if self.reference is None:
            self.reference = rotation.copy()
        self._a[:, self._acc] = kin.spatial_jacobian(self.frame)[3:]
        error = pin.log3(self.reference @ rotation.T)  # world axes
        self._b[:] = (self.kp * error - self.kd * kin.angular_velocity(self.frame)
                      - kin.spatial_bias_acceleration(self.frame)[3:])
        return self._a, self._b

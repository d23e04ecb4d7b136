"""Contacts as objects of the QP (TSID-style): each one owns its forces and constraints.

A :class:`PointContact` is a point foot on flat ground (normal +z, world frame). Bound to a
:class:`~wbc.qp.problem.VariableLayout` (block ``"f"`` holds 3 force entries per contact,
world frame [N]) it brings four terms of fixed dimensions:

* :attr:`PointContact.motion` (:class:`~wbc.qp.problem.Equality`, 3 rows): the stance foot
  does not accelerate, ``J_c a + Jdot_c v = 0``;
* :attr:`PointContact.friction` (:class:`~wbc.qp.problem.Inequality`, 4 rows): the
  linearized Coulomb cone, an inscribed pyramid ``|f_x|, |f_y| <= (mu / sqrt 2) f_z``;
* :attr:`PointContact.normal` (:class:`~wbc.qp.problem.Bound`, 3 entries): ``f_min <= f_z
  <= f_max`` (unilateral, with a minimum so the foot stays loaded);
* :attr:`PointContact.regularization` (:class:`~wbc.qp.problem.Task`, 3 rows): the force
  pulled towards a reference ``ctx.extras["force_reference"]`` (3 nc,).

An inactive contact (a swing foot) keeps its rows: its motion rows become ``0 = 0`` and
its forces are bounded to zero, so the QP's dimensions never change.
"""

from __future__ import annotations

import math

import numpy as np

from wbc.qp.problem import TickContext, VariableLayout

FORCE_BLOCK = "f"


class PointContact:
    """A frictional point contact of frame ``frame`` with flat ground.

    Args:
        frame: the contact frame's name (e.g. ``"FL_foot"``).
        friction: Coulomb coefficient mu the QP assumes [-].
        min_normal_force, max_normal_force: bounds of f_z while in contact [N].
        force_weight: weight of the force regularization [1/N^2].
    """

    def __init__(self, frame: str, friction: float = 0.6, min_normal_force: float = 10.0,
                 max_normal_force: float = 1500.0, force_weight: float = 1e-5) -> None:
        self.frame = frame
        self.friction = float(friction)
        self.min_normal_force = float(min_normal_force)
        self.max_normal_force = float(max_normal_force)
        self.force_weight = float(force_weight)
        self.active = True
        """Whether the foot is in stance (switch it; the QP keeps its dimensions)."""
        mu = self.friction / math.sqrt(2.0)
        self.pyramid = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu],
                                 [0.0, -1.0, -mu]])
        """The inscribed friction pyramid: ``pyramid @ f <= 0`` (4, 3) for the contact's
        force f (world frame) [-]."""
        self.stance_bounds = (np.array([-np.inf, -np.inf, self.min_normal_force]),
                              np.array([np.inf, np.inf, self.max_normal_force]))
        """(lower, upper) bounds of the force (3,) in stance [N]."""

    def bind(self, layout: VariableLayout, index: int) -> None:
        """Attach to the layout: this contact's forces are entries 3 index..3 index + 2 of
        block ``"f"``; builds the four terms."""
        block = layout.slice(FORCE_BLOCK)
        start = block.start + 3 * index
        self.force_slice = slice(start, start + 3)
        self.force_indices = np.arange(start, start + 3)
        self.index = index
        self.motion = _Motion(self, layout)
        self.friction_cone = _Friction(self, layout)
        self.normal = _NormalBound(self)
        self.regularization = _Regularization(self, layout)

    @property
    def terms(self) -> tuple:
        """(motion equality, friction inequality, normal bound, regularization task)."""
        return self.motion, self.friction_cone, self.normal, self.regularization


class _Motion:
    """J_c a = -Jdot_c v on the acceleration block (3 rows), world axes [m/s^2]."""

    def __init__(self, contact: PointContact, layout: VariableLayout) -> None:
        self.contact, self.dim = contact, 3
        self.name = f"contact_motion[{contact.frame}]"
        self._acc = layout.slice("a")
        self._a = np.zeros((3, layout.size))
        self._b = np.zeros(3)

    def equality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """Stance: the foot's acceleration vanishes; swing: 0 = 0."""
        if self.contact.active:
            self._a[:, self._acc] = ctx.kin.jacobian(self.contact.frame)
            np.negative(ctx.kin.bias_acceleration(self.contact.frame), out=self._b)
        else:
            self._a.fill(0.0)
            self._b.fill(0.0)
        return self._a, self._b


class _Friction:
    """|f_x| <= mu' f_z and |f_y| <= mu' f_z with mu' = mu / sqrt(2) (4 rows, <= 0)."""

    def __init__(self, contact: PointContact, layout: VariableLayout) -> None:
        self.contact, self.dim = contact, 4
        self.name = f"friction_cone[{contact.frame}]"
        self._c = np.zeros((4, layout.size))
        self._c[:, contact.force_slice] = contact.pyramid
        self._lo = np.full(4, -np.inf)
        self._hi = np.zeros(4)

    def inequality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Constant rows on flat ground."""
        return self._c, self._lo, self._hi


class _NormalBound:
    """f_z in [f_min, f_max] in stance; all three force entries zero in swing [N]."""

    def __init__(self, contact: PointContact) -> None:
        self.contact = contact
        self.name = f"normal_force[{contact.frame}]"
        self.indices = contact.force_indices
        self._stance = contact.stance_bounds
        self._swing = (np.zeros(3), np.zeros(3))

    def bounds(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """Stance or swing bounds."""
        return self._stance if self.contact.active else self._swing


class _Regularization:
    """force_weight ||f - f_ref||^2 with f_ref from ``ctx.extras["force_reference"]``."""

    def __init__(self, contact: PointContact, layout: VariableLayout) -> None:
        self.contact, self.dim = contact, 3
        self.name = f"force_regularization[{contact.frame}]"
        self.weight = contact.force_weight
        self.fixed_matrix = True  # A only selects the forces
        self._a = np.zeros((3, layout.size))
        self._a[:, contact.force_slice] = np.eye(3)
        self._rows = slice(3 * contact.index, 3 * contact.index + 3)

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A selects the contact's forces; b is its reference force."""
        return self._a, ctx.extras["force_reference"][self._rows]

"""Contacts of the whole-body QP (TSID-style): each one owns its forces and constraints.

A contact declares its force dimension d (a point foot 3, a flat foot's wrench 6, a
sole's four corner forces 12) and how its forces enter the dynamics: generalized forces
``J_c^T f`` with ``J_c = jacobian(kin)`` (d, nv). Bound to a
:class:`~wbc.qp.problem.VariableLayout` at offset ``start`` of the force block ``"f"``
(world axes [N, N m]), it brings four terms of fixed dimensions:

* :attr:`Contact.motion` (:class:`~wbc.qp.problem.Equality`, m rows, m = d but for a
  sole, whose four corners move as one rigid body: m = 6): the contact does not
  accelerate, ``J_m a + Jdot_m v = 0`` (``motion_jacobian``, ``motion_bias``; J_c itself
  for a point or a surface);
* :attr:`Contact.friction_cone` (:class:`~wbc.qp.problem.Inequality`): ``cone @ f <= 0``,
  the linearized friction cone (and, for a flat foot, the centre of pressure in its sole);
* :attr:`Contact.normal` (:class:`~wbc.qp.problem.Bound`, d entries): the stance bounds
  (unilateral, with a minimum normal force so the contact stays loaded);
* :attr:`Contact.regularization` (:class:`~wbc.qp.problem.Task`, d rows): the force
  pulled towards :attr:`Contact.target` [N, N m].

An inactive contact (a swing foot) keeps its rows: its motion rows become ``0 = 0`` and
its forces are bounded to zero, so the QP's dimensions never change.

Contact frames. A contact's forces, cone and bounds are in its :attr:`Contact.rotation`'s
axes, the ground's contact frame where the foot stands (columns t1, t2, n: the normal
last, :meth:`robots.terrain.Ground.frame`): its Jacobian and Jdot v are rotated into them,
``R^T J_c`` (:func:`to_contact_axes`), so that ``J_c^T f`` and the motion rows stay what
they are and the constant cone and bounds hold on any slope. None (flat ground, or a
swing foot) means world axes, with no arithmetic at all.

A new contact type is one subclass of :class:`Contact` that sets ``force_dim``, ``cone``
and the stance bounds and implements :meth:`Contact.jacobian` and :meth:`Contact.bias`;
:meth:`wbc.wholebody.formulation.WholeBodyFormulation.add_contact` takes it as it is.
"""

from __future__ import annotations

import math

import numpy as np

from wbc.qp.problem import TickContext, VariableLayout

FORCE_BLOCK = "f"


class Contact:
    """Base class of a frictional contact of frame ``frame`` with flat ground (normal +z).

    Subclasses set :attr:`force_dim`, :attr:`cone` (rows, d) and :attr:`stance_bounds`.

    Args:
        frame: the contact frame's name (e.g. ``"FL_foot"``).
        friction: Coulomb coefficient mu the QP assumes [-].
        min_normal_force, max_normal_force: bounds of f_z while in contact [N].
        force_weight: weight of the force regularization [1/N^2].
    """

    force_dim: int = 0
    feet: int = 1
    """How many of the robot's contact frames (its point feet) the contact stands on."""

    def __init__(self, frame: str, friction: float = 0.6, min_normal_force: float = 10.0,
                 max_normal_force: float = 1500.0, force_weight: float = 1e-5) -> None:
        self.frame = frame
        self.name = frame
        self.friction = float(friction)
        self.min_normal_force = float(min_normal_force)
        self.max_normal_force = float(max_normal_force)
        self.force_weight = float(force_weight)
        self.active = True
        """Whether the contact is in stance (switch it; the QP keeps its dimensions)."""
        self.target = np.zeros(self.force_dim)
        """The force the regularization pulls towards (d,) [N, N m], contact axes."""
        self.rotation: np.ndarray | None = None
        """The contact frame (3, 3) whose axes the forces are in (columns t1, t2, n, world
        axes): the ground's where the foot stands; None: the world's."""
        self.cap: np.ndarray | None = None
        """This tick's caps on the forces (d,) under the stance bounds (a contact ramping
        in or out; a cap below a lower bound lowers it), or None."""
        mu = self.friction / math.sqrt(2.0)
        self.pyramid = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu],
                                 [0.0, -1.0, -mu]])
        """The inscribed friction pyramid of the linear force: ``pyramid @ f[:3] <= 0``
        (4, 3) [-], world frame."""

    @property
    def cone(self) -> np.ndarray:
        """``cone @ f <= 0`` (rows, d): the contact's linearized cone."""
        raise NotImplementedError

    @property
    def stance_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) bounds of the force (d,) in stance [N, N m]."""
        lower, upper = np.full(self.force_dim, -np.inf), np.full(self.force_dim, np.inf)
        lower[2], upper[2] = self.min_normal_force, self.max_normal_force
        return lower, upper

    def jacobian(self, kin) -> np.ndarray:
        """J_c (d, nv), world axes: the contact's motion per unit of v."""
        raise NotImplementedError

    def bias(self, kin) -> np.ndarray:
        """Jdot_c v (d,), world axes: the contact's acceleration at a = 0."""
        raise NotImplementedError

    @property
    def motion_dim(self) -> int:
        """Rows m of the motion constraint: d, but for a contact whose force entries are
        not independent motions (a sole's corners)."""
        return self.force_dim

    def motion_jacobian(self, kin) -> np.ndarray:
        """J_m (m, nv): the rows whose acceleration a stance contact holds at zero."""
        return self.jacobian(kin)

    def motion_bias(self, kin) -> np.ndarray:
        """Jdot_m v (m,): those rows' acceleration at a = 0."""
        return self.bias(kin)

    def bind(self, layout: VariableLayout, start: int, index: int = 0) -> None:
        """Attach to the layout: this contact's forces are entries start..start + d - 1 of
        the decision vector (inside block ``"f"``); builds the four terms."""
        d = self.force_dim
        self.force_slice = slice(start, start + d)
        self.force_indices = np.arange(start, start + d)
        self.index = index
        """Position among the formulation's contacts."""
        self.motion = _Motion(self, layout)
        self.friction_cone = _Friction(self, layout)
        self.normal = _NormalBound(self)
        self.regularization = _Regularization(self, layout)

    @property
    def terms(self) -> tuple:
        """(motion equality, friction inequality, normal bound, regularization task)."""
        return self.motion, self.friction_cone, self.normal, self.regularization


class PointContact(Contact):
    """A point foot: 3 force entries (world frame [N]), an inscribed friction pyramid
    ``|f_x|, |f_y| <= (mu / sqrt 2) f_z`` and ``f_min <= f_z <= f_max``."""

    force_dim = 3

    @property
    def cone(self) -> np.ndarray:
        """The friction pyramid (4, 3)."""
        return self.pyramid

    def jacobian(self, kin) -> np.ndarray:
        """The frame origin's linear Jacobian (3, nv), contact axes."""
        jac = kin.jacobian(self.frame)
        return jac if self.rotation is None else self.rotation.T.dot(jac)

    def bias(self, kin) -> np.ndarray:
        """The frame origin's Jdot v (3,) [m/s^2], contact axes."""
        bias = kin.bias_acceleration(self.frame)
        return bias if self.rotation is None else self.rotation.T.dot(bias)


class SurfaceContact(Contact):
    """A flat rectangular sole: a wrench (f, m) of 6 entries [N, N m] at the frame's origin,
    world axes, with the friction pyramid on f and the centre of pressure inside the sole,
    ``|m_x| <= (width / 2) f_z`` and ``|m_y| <= (length / 2) f_z`` (for a sole whose x axis
    is the world's at the stance; no yaw-moment limit).

    Args:
        length, width: the sole's size along its x and y axes [m].
    """

    force_dim = 6

    def __init__(self, frame: str, length: float, width: float, **kwargs: float) -> None:
        if not (length > 0.0 and width > 0.0):
            raise ValueError(f"a sole needs a positive length and width, got {length}, {width}")
        self.length, self.width = float(length), float(width)
        super().__init__(frame, **kwargs)

    @property
    def cone(self) -> np.ndarray:
        """The friction pyramid on f and the centre-of-pressure rows (8, 6)."""
        rows = np.zeros((8, 6))
        rows[:4, :3] = self.pyramid
        half_w, half_l = 0.5 * self.width, 0.5 * self.length
        rows[4, [3, 2]], rows[5, [3, 2]] = (1.0, -half_w), (-1.0, -half_w)
        rows[6, [4, 2]], rows[7, [4, 2]] = (1.0, -half_l), (-1.0, -half_l)
        return rows

    def jacobian(self, kin) -> np.ndarray:
        """The frame's [linear; angular] Jacobian (6, nv), contact axes."""
        return to_contact_axes(kin.spatial_jacobian(self.frame), (self.rotation,), (6,))

    def bias(self, kin) -> np.ndarray:
        """The frame's [linear (classical); angular] Jdot v (6,), contact axes."""
        return to_contact_axes(kin.spatial_bias_acceleration(self.frame), (self.rotation,),
                               (6,))


class SoleContact(Contact):
    """A flat rectangular sole standing on its four corners (TSID's ``Contact6d``): four
    corner forces (12 entries, world axes [N], the corners in ``corners``' order), each in
    its friction pyramid with ``f_min / 4 <= f_z <= f_max / 4`` (the bounds are the sole's,
    a quarter on each corner), and one rigid-body motion constraint, the sole frame's
    spatial acceleration ``[a; alpha] = 0`` (6 rows). The four corners' 12 linear rows
    would say the same six times over (a rigid body has 6 degrees of freedom), which
    leaves the equality-constrained KKT matrix singular.

    The corner forces carry exactly the wrenches of a rigid sole whose centre of pressure
    stays inside it, so the plants, which see the corners as four point feet
    (:mod:`robots.soles`), and the QP agree on what the sole can push.

    Args:
        frame: the sole's centre frame (its z axis the sole's normal).
        corners: the four corner frames (:func:`robots.soles.corner_names`).
        friction, force_weight: per corner, as :class:`Contact`'s.
        min_normal_force, max_normal_force: the sole's [N], a quarter on each corner.
    """

    force_dim = 12
    feet = 4

    def __init__(self, frame: str, corners: tuple[str, ...], **kwargs: float) -> None:
        if len(corners) != 4:
            raise ValueError(f"a sole stands on 4 corners, got {len(corners)}: {corners}")
        self.corners = tuple(corners)
        super().__init__(frame, **kwargs)

    @property
    def cone(self) -> np.ndarray:
        """Each corner's friction pyramid (16, 12)."""
        rows = np.zeros((16, 12))
        for k in range(4):
            rows[4 * k:4 * k + 4, 3 * k:3 * k + 3] = self.pyramid
        return rows

    @property
    def stance_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Each corner's normal force within [f_min / 4, f_max / 4], its friction free (12,)."""
        lower, upper = np.full(12, -np.inf), np.full(12, np.inf)
        lower[2::3], upper[2::3] = 0.25 * self.min_normal_force, 0.25 * self.max_normal_force
        return lower, upper

    def jacobian(self, kin) -> np.ndarray:
        """The corners' linear Jacobians stacked (12, nv), contact axes."""
        jac = np.vstack([kin.jacobian(c) for c in self.corners])
        return to_contact_axes(jac, (self.rotation,), (12,))

    def bias(self, kin) -> np.ndarray:
        """The corners' Jdot v stacked (12,) [m/s^2], contact axes."""
        bias = np.concatenate([kin.bias_acceleration(c) for c in self.corners])
        return to_contact_axes(bias, (self.rotation,), (12,))

    @property
    def motion_dim(self) -> int:
        """6: the sole moves as one rigid body."""
        return 6

    def motion_jacobian(self, kin) -> np.ndarray:
        """The sole frame's [linear; angular] Jacobian (6, nv), world axes."""
        return kin.spatial_jacobian(self.frame)

    def motion_bias(self, kin) -> np.ndarray:
        """The sole frame's [linear (classical); angular] Jdot v (6,), world axes."""
        return kin.spatial_bias_acceleration(self.frame)


def to_contact_axes(stacked: np.ndarray, rotations, dims, inverse: bool = False
                    ) -> np.ndarray:
    """Rows (or entries) ``stacked`` (sum(dims), ...) of contacts of force dimensions
    ``dims`` from world axes into each one's contact axes: R^T on each 3-row block (a
    6-D contact's linear and angular halves alike); ``inverse`` maps contact axes back to
    world axes (R). A None rotation leaves its block alone; with none at all, ``stacked``
    itself is returned."""
    if all(r is None for r in rotations):
        return stacked
    out = np.array(stacked, float)
    start = 0
    for rotation, d in zip(rotations, dims, strict=True):
        if rotation is not None:
            m = rotation if inverse else rotation.T
            for block in range(start, start + d, 3):
                out[block:block + 3] = m.dot(stacked[block:block + 3])
        start += d
    return out


class _Motion:
    """J_m a = -Jdot_m v on the acceleration block (m rows)."""

    def __init__(self, contact: Contact, layout: VariableLayout) -> None:
        self.contact, self.dim = contact, contact.motion_dim
        self.name = f"contact_motion[{contact.name}]"
        self._acc = layout.slice("a")
        self._a = np.zeros((self.dim, layout.size))
        self._b = np.zeros(self.dim)

    def equality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """Stance: the contact's acceleration vanishes; swing: 0 = 0."""
        if self.contact.active:
            self._a[:, self._acc] = self.contact.motion_jacobian(ctx.kin)
            np.negative(self.contact.motion_bias(ctx.kin), out=self._b)
        else:
            self._a.fill(0.0)
            self._b.fill(0.0)
        return self._a, self._b


class _Friction:
    """``cone @ f <= 0`` (constant rows on flat ground)."""

    def __init__(self, contact: Contact, layout: VariableLayout) -> None:
        cone = contact.cone
        self.contact, self.dim = contact, cone.shape[0]
        self.name = f"friction_cone[{contact.name}]"
        self._c = np.zeros((self.dim, layout.size))
        self._c[:, contact.force_slice] = cone
        self._lo = np.full(self.dim, -np.inf)
        self._hi = np.zeros(self.dim)

    def inequality(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Constant rows on flat ground."""
        return self._c, self._lo, self._hi


class _NormalBound:
    """The stance bounds in stance; every force entry zero in swing [N, N m]."""

    def __init__(self, contact: Contact) -> None:
        self.contact = contact
        self.name = f"normal_force[{contact.name}]"
        self.indices = contact.force_indices
        self._stance = contact.stance_bounds
        self._swing = (np.zeros(contact.force_dim), np.zeros(contact.force_dim))

    def bounds(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """Stance bounds (under the contact's :attr:`Contact.cap`) or swing bounds."""
        if not self.contact.active:
            return self._swing
        cap = self.contact.cap
        if cap is None:
            return self._stance
        upper = np.minimum(self._stance[1], cap)
        return np.minimum(self._stance[0], upper), upper


class _Regularization:
    """force_weight ||f - target||^2 with the contact's :attr:`Contact.target`."""

    def __init__(self, contact: Contact, layout: VariableLayout) -> None:
        self.contact, self.dim = contact, contact.force_dim
        self.name = f"force_regularization[{contact.name}]"
        self.weight = contact.force_weight
        self.fixed_matrix = True  # A only selects the forces
        self._a = np.zeros((self.dim, layout.size))
        self._a[:, contact.force_slice] = np.eye(self.dim)

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """A selects the contact's forces; b is its target force."""
        return self._a, self.contact.target

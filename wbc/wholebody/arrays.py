"""The bundle of one whole-body tick's arrays and what the tick computes from it.

:class:`TickStructure` is what stays fixed over a run (dimensions, weights, cones,
limits), :class:`TickArrays` one tick's inputs, :class:`ToolMapping`, :class:`Reference`
and :class:`TickSolution` the steps' outputs (:mod:`wbc.wholebody.tick` computes them).
Plain float64 arrays of fixed shapes, world axes; units on each field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robots.linalg import spd_solve
from wbc.qp.solvers import SolveResult


@dataclass(frozen=True)
class TickStructure:
    """What the tick's arrays are read against, fixed over a run.

    Attributes:
        nv: size of v. na: actuated joints (the last ``na`` entries of v).
        manipulator: the entries of v of the joints that carry the tool (a slice where
            they are consecutive, else an index array).
        force_dims: each contact's force entries (3 a point, 6 a surface, 12 a sole's
            corners), in order.
        motion_dims: each contact's motion rows (its force entries, but 6 for a sole).
        cones: each contact's ``cone @ f <= 0`` rows (rows, d) [-].
        stance_lower, stance_upper: each force entry's bounds in stance (nf,) [N, N m].
        force_weight: each force entry's regularization weight (nf,) [1/N^2].
        tool_weight: per task row (k,) [-].
        trunk_weight: on a[:6] (6,) when ``floating_base``, else (0,) [-].
        posture_weight: on the actuated accelerations (na,) [-].
        effort_weight: (na,) [1/(N m)^2].
        swing_weight: a swing foot's 3 rows (3,) [-], or (0,) without swing tasks.
        projection_inverse_weight: W^-1 of the reference's projection (nv,) [-].
        effort_limit: |tau| per actuated joint (na,) [N m] (inf: unlimited).
        joint_bounds: entries of a with joint-limit acceleration bounds (nb,).
        floating_base: whether v starts with a free flyer's 6 entries.
    """

    nv: int
    na: int
    manipulator: slice | np.ndarray
    force_dims: tuple[int, ...]
    motion_dims: tuple[int, ...]
    cones: tuple[np.ndarray, ...]
    stance_lower: np.ndarray
    stance_upper: np.ndarray
    force_weight: np.ndarray
    tool_weight: np.ndarray
    trunk_weight: np.ndarray
    posture_weight: np.ndarray
    effort_weight: np.ndarray
    swing_weight: np.ndarray
    projection_inverse_weight: np.ndarray
    effort_limit: np.ndarray
    joint_bounds: np.ndarray
    floating_base: bool
    cache: dict = field(default_factory=dict, compare=False, repr=False)
    """What :mod:`wbc.wholebody.tick` derives from the structure, kept (stance patterns,
    the QP's constant parts)."""

    @classmethod
    def of_formulation(cls, form, effort_limit: np.ndarray,
                       projection_inverse_weight: np.ndarray,
                       swing_task: str | None) -> TickStructure:
        """The structure of ``qp_wbc``'s :class:`~wbc.wholebody.formulation.WholeBodyFormulation`
        ``form``: its contacts, and the weights of its built-in tasks ``tool``, ``trunk``
        (on a floating base), ``posture``, ``effort`` and ``swing_task`` (one swing foot's
        task, or None without swing tasks)."""
        robot, contacts = form.robot, form.contacts
        tool = form.task("tool")  # (its dimension)
        return cls(
            nv=robot.model.nv, na=len(robot.actuated),
            manipulator=(robot.manipulator_rows if isinstance(robot.manipulator_rows, slice)
                         else np.asarray(robot.manipulator_rows, dtype=int)),
            force_dims=tuple(c.force_dim for c in contacts),
            motion_dims=tuple(c.motion_dim for c in contacts),
            cones=tuple(c.cone for c in contacts),
            stance_lower=_stack([c.stance_bounds[0] for c in contacts]),
            stance_upper=_stack([c.stance_bounds[1] for c in contacts]),
            force_weight=_stack([np.full(c.force_dim, c.force_weight) for c in contacts]),
            tool_weight=_rows(form, "tool", tool.dim),
            trunk_weight=_rows(form, "trunk", 6) if robot.floating_base else np.zeros(0),
            posture_weight=_rows(form, "posture", len(robot.actuated)),
            effort_weight=_rows(form, "effort", len(robot.actuated)),
            swing_weight=_rows(form, swing_task, 3) if swing_task else np.zeros(0),
            projection_inverse_weight=np.asarray(projection_inverse_weight, float),
            effort_limit=np.asarray(effort_limit, float),
            joint_bounds=form.joint_limits.indices, floating_base=robot.floating_base)

    @property
    def nf(self) -> int:
        """Stacked force entries of all contacts."""
        return sum(self.force_dims)

    @property
    def n(self) -> int:
        """Size of the decision x = [a; f]."""
        return self.nv + self.nf

    @property
    def force_starts(self) -> tuple[int, ...]:
        """Each contact's first entry in the stacked forces."""
        return tuple(np.cumsum((0,) + self.force_dims[:-1]).tolist()) if self.force_dims else ()

    @property
    def n_eq(self) -> int:
        """Equality rows of the tick's QP: the unactuated dynamics, each contact's motion."""
        return (self.nv - self.na) + self.nm

    @property
    def n_in(self) -> int:
        """Inequality rows of the tick's QP: the efforts, each contact's cone."""
        return self.na + sum(c.shape[0] for c in self.cones)

    @property
    def rigid_motion(self) -> bool:
        """Whether some contact's motion rows are not its force rows (a sole): the tick
        then reads :attr:`TickArrays.motion_jacobian`."""
        return self.motion_dims != self.force_dims

    @property
    def nm(self) -> int:
        """Stacked motion rows of all contacts."""
        return sum(self.motion_dims)

    @property
    def motion_starts(self) -> tuple[int, ...]:
        """Each contact's first row in the stacked motion rows."""
        return (tuple(np.cumsum((0,) + self.motion_dims[:-1]).tolist()) if self.motion_dims
                else ())


@dataclass(slots=True)
class TickArrays:
    """One tick's inputs, the controller's model at the measured state (world axes).

    Attributes:
        mass_matrix: M(q) (nv, nv). nonlinear_effects: h(q, v) (nv,) [N, N m].
        tool_force: the L1-augmented command F (k,) [N].
        tool_jacobian: J (k, nv) and tool_bias: Jdot v (k,) [m/s^2] of the task point.
        contact_jacobian: every contact's J_c stacked (nf, nv); contact_bias: their
            Jdot_c v (nf,) (a point contact's 3 linear rows; a surface's 6 spatial rows;
            a sole's corners' 12 linear rows).
        stance: each contact's stance flag (nc,) bool.
        swing_target: each contact's swing acceleration (nc, 3) [m/s^2], NaN where it has
            none (in stance, or no target).
        posture_acceleration: a_post, the posture PD with the trunk's rows (nv,).
        force_plan: the planned forces (nf,) [N], or None for the least-norm split.
        joint_lower, joint_upper: acceleration bounds of ``joint_bounds`` (nb,).
        force_upper: this tick's caps on the stacked forces (nf,) [N, N m] under the stance
            bounds (a contact ramping in or out: :mod:`wbc.legged.force_ramp`), or None; a
            cap below a lower bound lowers it.
        motion_jacobian, motion_bias: every contact's motion rows J_m (nm, nv) and
            Jdot_m v (nm,) where they differ from its force rows (a sole's 6 rigid-body
            rows, :class:`~wbc.wholebody.contacts.SoleContact`); None: J_c and Jdot_c v.
    """

    mass_matrix: np.ndarray
    nonlinear_effects: np.ndarray
    tool_force: np.ndarray
    tool_jacobian: np.ndarray
    tool_bias: np.ndarray
    contact_jacobian: np.ndarray
    contact_bias: np.ndarray
    stance: np.ndarray
    swing_target: np.ndarray
    posture_acceleration: np.ndarray
    force_plan: np.ndarray | None
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    force_upper: np.ndarray | None = None
    motion_jacobian: np.ndarray | None = None
    motion_bias: np.ndarray | None = None

    @property
    def motion_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(J_m, Jdot_m v): the rows a stance contact holds still."""
        if self.motion_jacobian is None or self.motion_bias is None:
            return self.contact_jacobian, self.contact_bias
        return self.motion_jacobian, self.motion_bias

    @classmethod
    def of_formulation(cls, form, ctx, structure: TickStructure, swing_tasks,
                       force_plan: np.ndarray | None,
                       posture_acceleration: np.ndarray,
                       contact_jacobian: np.ndarray | None = None,
                       contact_bias: np.ndarray | None = None,
                       force_upper: np.ndarray | None = None) -> TickArrays:
        """This tick's arrays from ``qp_wbc``'s formulation ``form`` at ``ctx`` (its
        ``mass_matrix``, ``nonlinear_effects``, ``force`` and kinematics): every contact's
        stance flag, Jacobian and Jdot v (``contact_jacobian`` and ``contact_bias`` when the
        caller has them stacked already: the compiled pass); the targets of the swing tasks
        whose feet are in the air; the planned forces (zeros for contacts of the user's
        after the feet); the joint-limit bounds."""
        kin, task, contacts = ctx.kin, ctx.task, form.contacts
        swinging = [swing for swing in swing_tasks
                    if swing.target is not None and not swing.contact.active]
        if swinging:
            swing_target = np.full((len(contacts), 3), np.nan)
            for swing in swinging:
                swing_target[swing.contact.index] = swing.target
        else:  # (no foot in the air: one read-only array per structure)
            swing_target = structure.cache.get("no_swing")
            if swing_target is None or swing_target.shape[0] != len(contacts):
                swing_target = np.full((len(contacts), 3), np.nan)
                swing_target.setflags(write=False)
                structure.cache["no_swing"] = swing_target
        if force_plan is not None and structure.nf != force_plan.shape[0]:
            force_plan = np.concatenate([force_plan,
                                         np.zeros(structure.nf - force_plan.shape[0])])
        if force_upper is not None and structure.nf != force_upper.shape[0]:
            force_upper = np.concatenate([force_upper,
                                          np.full(structure.nf - force_upper.shape[0], np.inf)])
        limits = form.joint_limits
        lower, upper = limits.bounds(ctx) if limits.active else (_EMPTY, _EMPTY)
        if contact_jacobian is None or contact_bias is None:
            contact_jacobian = (np.vstack([c.jacobian(kin) for c in contacts]) if contacts
                                else np.zeros((0, structure.nv)))
            contact_bias = np.concatenate([c.bias(kin) for c in contacts]) if contacts \
                else _EMPTY
        motion_jacobian = motion_bias = None
        if structure.rigid_motion:
            motion_jacobian = np.vstack([c.motion_jacobian(kin) for c in contacts])
            motion_bias = np.concatenate([c.motion_bias(kin) for c in contacts])
        return cls(
            ctx.mass_matrix, ctx.nonlinear_effects, ctx.force, task.jacobian,
            task.bias_acceleration, contact_jacobian, contact_bias,
            np.array([c.active for c in contacts], dtype=bool), swing_target,
            posture_acceleration, force_plan, lower, upper, force_upper, motion_jacobian,
            motion_bias)


_EMPTY = np.zeros(0)


@dataclass(slots=True)
class ToolMapping:
    """The paper's mapping of F to the tool's acceleration at one tick.

    Attributes:
        acceleration: a_des (k,) [m/s^2]. inverse_lambda: J_m M_mm^-1 J_m^T (k, k).
        drift: J_m M_mm^-1 h_m (k,) [m/s^2].
    """

    acceleration: np.ndarray
    inverse_lambda: np.ndarray
    drift: np.ndarray

    def force(self, tool_jacobian: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The F whose mapping gives the tool acceleration J a + Jdot v of ``a`` [N]."""
        return spd_solve(self.inverse_lambda, tool_jacobian.dot(a) + self.drift)


@dataclass(slots=True)
class Reference:
    """The consistent reference of one tick.

    Attributes:
        a_ref (nv,), f_ref (nf,), tau_ref (na,), x_ref = [a_ref; f_ref].
        rows, rhs: the projection's rows (stance, swing, tool) and their right side.
        row_weights: each row's weight in the QP (0: a stance foot's equality row).
        dynamics: D = [M, -J_c^T] (nv, n): tau(x) = D[na rows] x + h[na rows].
    """

    a_ref: np.ndarray
    f_ref: np.ndarray
    tau_ref: np.ndarray
    x_ref: np.ndarray
    rows: np.ndarray
    rhs: np.ndarray
    row_weights: np.ndarray
    dynamics: np.ndarray


@dataclass(slots=True)
class TickSolution:
    """What :func:`solve_tick` returns.

    Attributes:
        result: the solver's answer (``status`` ``"reference"`` or ``"equality"`` for a
            shortcut); ``result.x`` = [a; f].
        path: ``"reference"``, ``"equality"`` or ``"qp"``.
        tau: the efforts E x + e (na,) [N m], unclipped.
        tool, reference: steps 1 and 2 of the module docstring.
        assembly_time_s: the time spent writing the QP (0 when none was written) [s].
        applied_force: the F whose paper mapping gives the tool acceleration of
            ``result.x`` (:meth:`ToolMapping.force`) [N]; None where x is not finite.
    """

    result: SolveResult
    path: str
    tau: np.ndarray
    tool: ToolMapping
    reference: Reference
    assembly_time_s: float = 0.0
    applied_force: np.ndarray | None = None


def _stack(parts: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0)


def _rows(form, task: str, dim: int) -> np.ndarray:
    """The task's weight per row (dim,)."""
    return np.broadcast_to(np.asarray(form.weight(task), float), (dim,)).copy()

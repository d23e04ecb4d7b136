"""The seam of the whole-body tick: one bundle of arrays in, the solution out.

``qp_wbc``'s tick after the legged plan is a function of a few arrays: the controller
model's M and h, the tool's and the contacts' Jacobians and Jdot v, the tool force F, the
stance, the swing feet's targets, the posture/trunk PD acceleration, the planned forces
and the joint-limit bounds (:class:`TickArrays`), and of what stays fixed over a run
(dimensions, weights, cones, limits: :class:`TickStructure`). :func:`solve_tick` maps them
to the solution (:class:`TickSolution`) in three exact steps:

1. the tool's acceleration a_des = J_m M_mm^-1 (J_m^T F - h_m) + Jdot v
   (:func:`tool_acceleration`);
2. the consistent reference x_ref = (a_ref, f_ref) and tau_ref = tau(x_ref)
   (:func:`consistent_reference`): a_post projected onto the stance, swing and tool rows
   in the metric of the task weights, f_ref the plan or the least-norm split of the
   trunk's wrench;
3. x_ref when the tick's arrays prove it optimal
   (:func:`~wbc.wholebody.reference_check.reference_optimal_objective`), else the QP assembled from
   the arrays (:func:`assemble`) solved by the equality shortcut or the backend
   (:func:`wbc.qp.shortcuts.solve_with_shortcuts`).

The QP :func:`assemble` writes is the one :class:`~wbc.wholebody.formulation.WholeBodyFormulation`
stacks from ``qp_wbc``'s built-in tasks and point or surface contacts (tested equal to
rounding); it is written out for this one problem, without the formulation's generic
terms, so that a compiled implementation can take the same arrays and return the same
numbers. The numpy code here is that implementation's reference. Everything is plain
float64 arrays of fixed shapes; the only state is the workspace (preallocated buffers,
the backend's warm start).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from robots.linalg import least_squares, spd_solve
from wbc.qp.problem import DenseQP
from wbc.qp.shortcuts import path_of, solve_with_shortcuts
from wbc.qp.solvers import QPSolver, SolveResult
from wbc.wholebody.arrays import (
    Reference,
    TickArrays,
    TickSolution,
    TickStructure,
    ToolMapping,
)
from wbc.wholebody.reference_check import reference_optimal_objective


@dataclass
class TickWorkspace:
    """Buffers and warm start kept between ticks of one structure (not part of the
    answer beyond the backend's tolerance)."""

    structure: TickStructure
    solver: QPSolver
    qp: DenseQP = field(init=False)

    def __post_init__(self) -> None:
        s = self.structure
        self.qp = DenseQP.zeros(s.n, s.n_eq, s.n_in)


def tool_acceleration(s: TickStructure, t: TickArrays) -> ToolMapping:
    """Step 1: a_des = J_m M_mm^-1 (J_m^T F - h_m) + Jdot v."""
    cols = s.manipulator
    j_m = t.tool_jacobian[:, cols]
    m_mm = (t.mass_matrix[cols, cols] if isinstance(cols, slice)
            else t.mass_matrix[np.ix_(cols, cols)])
    minv = spd_solve(m_mm, np.column_stack([j_m.T, t.nonlinear_effects[cols]]))
    inverse_lambda = j_m.dot(minv[:, :-1])
    drift = j_m.dot(minv[:, -1])
    return ToolMapping(inverse_lambda.dot(t.tool_force) - drift + t.tool_bias,
                       inverse_lambda, drift)


def consistent_reference(s: TickStructure, t: TickArrays, a_des: np.ndarray) -> Reference:
    """Step 2: a_ref, f_ref, tau_ref (see the module docstring)."""
    p = stance_pattern(s, t)
    jc = t.contact_jacobian
    jm, bias = t.motion_rows
    a_mat = np.vstack((jm[p.rows], t.tool_jacobian))
    b_vec = np.concatenate((-bias[p.stance_rows],
                            t.swing_target[p.swing_contacts].ravel() - bias[p.swing_rows],
                            a_des - t.tool_bias))
    a_post = t.posture_acceleration
    winv_at = s.projection_inverse_weight[:, None] * a_mat.T
    a_ref = a_post + winv_at.dot(spd_solve(a_mat.dot(winv_at), b_vec - a_mat.dot(a_post)))
    dynamics = np.concatenate((t.mass_matrix, -jc.T), axis=1)
    if t.force_plan is not None:
        f_ref = np.asarray(t.force_plan, float)
    else:
        f_ref = _least_norm_forces(s, t, a_ref, dynamics, p)
    x_ref = np.concatenate((a_ref, f_ref))
    return Reference(a_ref, f_ref, efforts(s, t, dynamics, x_ref), x_ref, a_mat, b_vec,
                     p.row_weights, dynamics)


def efforts(s: TickStructure, t: TickArrays, dynamics: np.ndarray,
            x: np.ndarray) -> np.ndarray:
    """tau(x) (na,) [N m] for x = [a; f]: the actuated rows of D x + h, with D = [M, -J_c^T]
    (``Reference.dynamics``)."""
    first = s.nv - s.na
    return dynamics[first:].dot(x) + t.nonlinear_effects[first:]


def _least_norm_forces(s: TickStructure, t: TickArrays, a_ref: np.ndarray,
                       dynamics: np.ndarray, p: StancePattern) -> np.ndarray:
    """The least-norm stance forces that carry the trunk rows of M a_ref + h."""
    if not s.floating_base or not p.stance_rows.size:
        return np.zeros(s.nf)
    wrench = t.mass_matrix[:6].dot(a_ref) + t.nonlinear_effects[:6]
    carried = dynamics[:6, s.nv:]  # -J_c,base^T
    if p.carried is not None:  # a swing foot carries nothing
        carried = carried * p.carried
    return -least_squares(carried, wrench)


def assemble(s: TickStructure, t: TickArrays, tool: ToolMapping, ref: Reference,
             qp: DenseQP) -> DenseQP:
    """Write this tick's QP into ``qp`` (the QP of ``qp_wbc``'s built-in terms):
    tool, trunk, posture, swing, force and effort tasks; the unactuated dynamics and the
    stance feet's motion as equalities; efforts and cones as inequalities; stance and
    joint-limit bounds. The tool and swing tasks are the projection's weighted rows
    (``ref.rows``, ``ref.rhs``; a stance foot's rows weigh 0), the trunk, posture and force
    tasks a diagonal towards x_ref."""
    p = stance_pattern(s, t)
    nv, first = s.nv, s.nv - s.na
    effort = ref.dynamics[first:]
    e = t.nonlinear_effects[first:]
    residual = ref.tau_ref - e
    # H/2 and -g/2 as sums of w A^T A and w A^T b
    hess, grad = qp.H, qp.g
    w_effort = s.effort_weight
    np.matmul(effort.T, w_effort[:, None] * effort, out=hess)
    np.matmul(w_effort * residual, effort, out=grad)
    weighted = ref.row_weights[:, None] * ref.rows
    hess[:nv, :nv] += ref.rows.T.dot(weighted)
    grad[:nv] += ref.rhs.dot(weighted)
    diagonal = _constants(s).diagonal
    hess.flat[::s.n + 1] += diagonal
    grad += diagonal * ref.x_ref
    hess *= 2.0
    grad *= -2.0
    qp.constant = float(ref.rhs.dot(ref.row_weights * ref.rhs)
                        + diagonal.dot(ref.x_ref * ref.x_ref)
                        + residual.dot(w_effort * residual))
    # equalities: the unactuated dynamics, then each contact's motion (0 = 0 in swing)
    qp.A[:first] = ref.dynamics[:first]
    qp.b[:first] = -t.nonlinear_effects[:first]
    qp.A[first:] = 0.0
    qp.b[first:] = 0.0
    jm, bias = t.motion_rows
    qp.A[first + p.stance_rows, :nv] = jm[p.stance_rows]
    qp.b[first + p.stance_rows] = -bias[p.stance_rows]
    # inequalities: the efforts, then each contact's (constant) cone
    qp.C[:s.na] = effort
    np.subtract(-s.effort_limit, e, out=qp.l[:s.na])
    np.subtract(s.effort_limit, e, out=qp.u[:s.na])
    constants = _constants(s)
    qp.C[s.na:] = constants.cones
    qp.l[s.na:], qp.u[s.na:] = -np.inf, 0.0
    # bounds: the stance pattern's on the forces, the joint limits' on a
    lower, upper = qp.lb, qp.ub
    lower[:nv], upper[:nv] = -np.inf, np.inf
    lower[nv:], upper[nv:] = force_bounds(p, t)
    if s.joint_bounds.size:
        lower[s.joint_bounds] = t.joint_lower
        upper[s.joint_bounds] = t.joint_upper
    return qp


def reference_objective(s: TickStructure, t: TickArrays, ref: Reference) -> float | None:
    """The objective at x_ref when the tick's arrays prove it optimal, else None
    (:func:`~wbc.wholebody.reference_check.reference_optimal_objective`)."""
    first = s.nv - s.na
    residual = ref.dynamics[:first].dot(ref.x_ref) + t.nonlinear_effects[:first]
    joint = ((s.joint_bounds, t.joint_lower, t.joint_upper) if s.joint_bounds.size else None)
    p = stance_pattern(s, t)
    return reference_optimal_objective(
        ref.rows, ref.rhs, ref.row_weights, ref.a_ref, ref.f_ref, ref.tau_ref, residual,
        s.effort_limit, force_bounds(p, t), p.stance_cone, joint)


def force_bounds(p: StancePattern, t: TickArrays) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of the stacked forces this tick: the stance pattern's, under the
    tick's caps ``t.force_upper`` where given (a cap below a lower bound lowers it)."""
    if t.force_upper is None:
        return p.force_lower, p.force_upper
    upper = np.minimum(p.force_upper, t.force_upper)
    return np.minimum(p.force_lower, upper), upper


def solve_tick(t: TickArrays, workspace: TickWorkspace, shortcuts: bool = True) -> TickSolution:
    """The tick's solution from its arrays (see the module docstring; without
    ``shortcuts`` the assembled QP goes straight to the backend)."""
    s = workspace.structure
    tool = tool_acceleration(s, t)
    return solve_from_reference(t, tool, consistent_reference(s, t, tool.acceleration),
                                workspace, shortcuts)


def solve_from_reference(t: TickArrays, tool: ToolMapping, ref: Reference,
                         workspace: TickWorkspace, shortcuts: bool = True) -> TickSolution:
    """Step 3 of the module docstring, after steps 1 and 2 (without ``shortcuts``, the
    assembled QP goes straight to the backend)."""
    s = workspace.structure
    start = time.perf_counter()
    objective = reference_objective(s, t, ref) if shortcuts else None
    assembly = 0.0
    if objective is not None:
        result = SolveResult(ref.x_ref.copy(), True, "reference", 0,
                             time.perf_counter() - start, objective)
    else:
        start = time.perf_counter()
        qp = assemble(s, t, tool, ref, workspace.qp)
        assembly = time.perf_counter() - start
        if not qp.is_finite():
            result = SolveResult(np.full(s.n, np.nan), False, "non-finite QP data", 0, 0.0,
                                 float("nan"))
        else:
            # (the reference check above decided path 1: only the KKT solve is left)
            result = ((solve_with_shortcuts(qp, None) if shortcuts else None)
                      or workspace.solver.solve(qp))
    tau = efforts(s, t, ref.dynamics, result.x)
    return TickSolution(result, path_of(result), tau, tool, ref, assembly,
                        applied_force(tool, t, result.x))


def applied_force(tool: ToolMapping, t: TickArrays, x: np.ndarray) -> np.ndarray | None:
    """The F [N] whose paper mapping gives the tool acceleration of the solution x (the
    force the tool's L1 predictor is told), or None where x is not finite."""
    a = x[:t.mass_matrix.shape[0]]
    if not np.isfinite(a).all():
        return None
    return tool.force(t.tool_jacobian, a)


@dataclass(frozen=True)
class StancePattern:
    """What a tick's stance and swing targets select, kept per pattern.

    Attributes:
        stance: each contact's stance flag. stance_rows: the stance contacts' rows of the
            stacked motion rows J_m (J_c but for a sole). swing_rows: the first 3 rows of
            each swing contact with a target;
            swing_contacts: those contacts. rows: stance_rows then swing_rows.
        row_weights: the projection rows' weights in the QP (stance 0, swing, tool).
        force_lower, force_upper: the force bounds (nf,) (swing: 0).
        stance_cone: the stance contacts' cone rows on the stacked forces (rows, nf).
        carried: 1 for a stance force entry, 0 for a swing one (nf,), or None when all
            stand.
    """

    stance: tuple[bool, ...]
    stance_rows: np.ndarray
    swing_rows: np.ndarray
    swing_contacts: np.ndarray
    rows: np.ndarray
    row_weights: np.ndarray
    force_lower: np.ndarray
    force_upper: np.ndarray
    stance_cone: np.ndarray
    carried: np.ndarray | None


def stance_pattern(s: TickStructure, t: TickArrays) -> StancePattern:
    """The :class:`StancePattern` of this tick's stance and swing targets (cached on the
    structure)."""
    swinging = ~np.isnan(t.swing_target[:, 0]) & ~t.stance if s.swing_weight.size else None
    key = (t.stance.tobytes(), None if swinging is None else swinging.tobytes())
    cache = s.cache
    pattern = cache.get(key)
    if pattern is None:
        pattern = cache[key] = _make_pattern(s, t.stance, swinging)
    return pattern


def _make_pattern(s: TickStructure, stance: np.ndarray,
                  swinging: np.ndarray | None) -> StancePattern:
    stance_rows, swing_rows, swing_contacts = [], [], []
    lower, upper = np.zeros(s.nf), np.zeros(s.nf)
    cones = [np.zeros((0, s.nf))]
    for i, (start, d, row, m) in enumerate(zip(s.force_starts, s.force_dims,
                                               s.motion_starts, s.motion_dims, strict=True)):
        if stance[i]:
            stance_rows.extend(range(row, row + m))
            lower[start:start + d] = s.stance_lower[start:start + d]
            upper[start:start + d] = s.stance_upper[start:start + d]
            cone = np.zeros((s.cones[i].shape[0], s.nf))
            cone[:, start:start + d] = s.cones[i]
            cones.append(cone)
        elif swinging is not None and swinging[i]:
            swing_rows.extend(range(row, row + 3))
            swing_contacts.append(i)
    weights = np.concatenate([np.zeros(len(stance_rows))]
                             + [s.swing_weight] * len(swing_contacts) + [s.tool_weight])
    carried = None if stance.all() else np.repeat(stance.astype(float), s.force_dims)
    return StancePattern(tuple(bool(x) for x in stance), _index(stance_rows),
                         _index(swing_rows), _index(swing_contacts),
                         _index(stance_rows + swing_rows), weights, lower, upper,
                         np.vstack(cones), carried)


def _index(rows: list[int]) -> np.ndarray:
    return np.asarray(rows, dtype=int)


@dataclass(frozen=True)
class _Constants:
    """The structure's constant parts of the QP: the tasks' diagonal towards x_ref (trunk,
    posture, forces) and the cones' rows."""

    diagonal: np.ndarray
    cones: np.ndarray


def _constants(s: TickStructure) -> _Constants:
    constants = s.cache.get("constants")
    if constants is None:
        diagonal = np.zeros(s.n)
        diagonal[s.nv - s.na:s.nv] = s.posture_weight
        if s.floating_base:
            diagonal[:6] = s.trunk_weight
        diagonal[s.nv:] = s.force_weight
        cones = np.zeros((sum(c.shape[0] for c in s.cones), s.n))
        row = 0
        for start, d, cone in zip(s.force_starts, s.force_dims, s.cones, strict=True):
            cones[row:row + cone.shape[0], s.nv + start:s.nv + start + d] = cone
            row += cone.shape[0]
        constants = s.cache["constants"] = _Constants(diagonal, cones)
    return constants

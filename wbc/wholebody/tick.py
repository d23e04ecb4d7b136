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
   (:class:`~wbc.wholebody.reference_check.ReferenceCheck`), else the QP assembled from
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
from wbc.qp.shortcuts import PATHS, solve_with_shortcuts
from wbc.qp.solvers import QPSolver, SolveResult
from wbc.wholebody.arrays import (
    Reference,
    TickArrays,
    TickSolution,
    TickStructure,
    ToolMapping,
)
from wbc.wholebody.reference_check import ReferenceCheck

SHORTCUT_PATHS = PATHS[:2]
"""The paths that solve no QP (``"reference"``, ``"equality"``)."""


@dataclass
class TickWorkspace:
    """Buffers and warm start kept between ticks of one structure (not part of the
    answer beyond the backend's tolerance)."""

    structure: TickStructure
    solver: QPSolver
    check: ReferenceCheck = field(init=False)
    qp: DenseQP = field(init=False)

    def __post_init__(self) -> None:
        s = self.structure
        contacts = [_ConeView(d, c, s.stance_lower[i:i + d], s.stance_upper[i:i + d])
                    for d, c, i in zip(s.force_dims, s.cones, s.force_starts, strict=True)]
        self.check = ReferenceCheck(contacts, s.effort_limit)
        n_eq = (s.nv - s.na) + s.nf
        n_in = s.na + sum(c.shape[0] for c in s.cones)
        self.qp = DenseQP.zeros(s.n, n_eq, n_in)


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
    rows, rhs, weights = [], [], []
    swing_rows, swing_rhs = [], []
    for start, d, down, target in zip(s.force_starts, s.force_dims, t.stance, t.swing_target,
                                      strict=True):
        if down:
            rows.append(t.contact_jacobian[start:start + d])
            rhs.append(-t.contact_bias[start:start + d])
            weights.append(np.zeros(d))
        elif s.swing_weight.size and not np.isnan(target[0]):
            swing_rows.append(t.contact_jacobian[start:start + 3])
            swing_rhs.append(target - t.contact_bias[start:start + 3])
    weights += [s.swing_weight] * len(swing_rows)
    a_mat = np.vstack(rows + swing_rows + [t.tool_jacobian])
    b_vec = np.concatenate(rhs + swing_rhs + [a_des - t.tool_bias])
    a_post = t.posture_acceleration
    winv_at = s.projection_inverse_weight[:, None] * a_mat.T
    a_ref = a_post + winv_at.dot(spd_solve(a_mat.dot(winv_at), b_vec - a_mat.dot(a_post)))
    dynamics = np.empty((s.nv, s.n))
    dynamics[:, :s.nv] = t.mass_matrix
    np.negative(t.contact_jacobian.T, out=dynamics[:, s.nv:])
    if t.force_plan is not None:
        f_ref = np.asarray(t.force_plan, float)
    else:
        f_ref = _least_norm_forces(s, t, a_ref, dynamics)
    x_ref = np.concatenate([a_ref, f_ref])
    first = s.nv - s.na
    tau_ref = dynamics[first:].dot(x_ref) + t.nonlinear_effects[first:]
    return Reference(a_ref, f_ref, tau_ref, x_ref, a_mat, b_vec,
                     np.concatenate(weights + [s.tool_weight]), dynamics)


def _least_norm_forces(s: TickStructure, t: TickArrays, a_ref: np.ndarray,
                       dynamics: np.ndarray) -> np.ndarray:
    """The least-norm stance forces that carry the trunk rows of M a_ref + h."""
    if not s.floating_base or not t.stance.any():
        return np.zeros(s.nf)
    wrench = t.mass_matrix[:6].dot(a_ref) + t.nonlinear_effects[:6]
    carried = dynamics[:6, s.nv:]  # -J_c,base^T
    if not t.stance.all():
        carried = carried * np.repeat(t.stance.astype(float), s.force_dims)
    return -least_squares(carried, wrench)


def assemble(s: TickStructure, t: TickArrays, tool: ToolMapping, ref: Reference,
             qp: DenseQP) -> DenseQP:
    """Write this tick's QP into ``qp`` (the QP of ``qp_wbc``'s built-in terms):
    tool, trunk, posture, swing, force and effort tasks; the unactuated dynamics and the
    stance feet's motion as equalities; efforts and cones as inequalities; stance and
    joint-limit bounds."""
    nv, first = s.nv, s.nv - s.na
    effort = ref.dynamics[first:]
    e = t.nonlinear_effects[first:]
    # H/2 and -g/2 as sums of w A^T A and w A^T b
    hess, grad = qp.H, qp.g
    w_effort = s.effort_weight
    np.matmul(effort.T, w_effort[:, None] * effort, out=hess)
    residual = ref.tau_ref - e
    np.matmul(w_effort * residual, effort, out=grad)
    j = t.tool_jacobian
    wj = s.tool_weight[:, None] * j
    hess[:nv, :nv] += j.T.dot(wj)
    b_tool = tool.acceleration - t.tool_bias
    grad[:nv] += b_tool.dot(wj)
    constant = float(b_tool.dot(s.tool_weight * b_tool))
    diagonal = np.zeros(s.n)
    diagonal[first:nv] = s.posture_weight
    target = ref.a_ref.copy()
    if s.floating_base:
        diagonal[:6] = s.trunk_weight
    else:
        target[:first] = 0.0
    diagonal[nv:] = s.force_weight
    target = np.concatenate([target, ref.f_ref])
    for start, down, swing in zip(s.force_starts, t.stance, t.swing_target, strict=True):
        if not down and s.swing_weight.size and not np.isnan(swing[0]):
            jc = t.contact_jacobian[start:start + 3]
            b_swing = swing - t.contact_bias[start:start + 3]
            w_jc = s.swing_weight[:, None] * jc
            hess[:nv, :nv] += jc.T.dot(w_jc)
            grad[:nv] += b_swing.dot(w_jc)
            constant += float(b_swing.dot(s.swing_weight * b_swing))
    hess[np.diag_indices(s.n)] += diagonal
    grad += diagonal * target
    hess *= 2.0
    grad *= -2.0
    qp.constant = constant + float(diagonal.dot(target * target)) \
        + float(residual.dot(w_effort * residual))
    # equalities: the unactuated dynamics, then each contact's motion (0 = 0 in swing)
    qp.A[:first] = ref.dynamics[:first]
    qp.b[:first] = -t.nonlinear_effects[:first]
    qp.A[first:] = 0.0
    qp.b[first:] = 0.0
    lower, upper = qp.lb, qp.ub
    lower[:nv], upper[:nv] = -np.inf, np.inf
    row = first
    for start, d, down in zip(s.force_starts, s.force_dims, t.stance, strict=True):
        force = slice(nv + start, nv + start + d)
        if down:
            qp.A[row:row + d, :nv] = t.contact_jacobian[start:start + d]
            qp.b[row:row + d] = -t.contact_bias[start:start + d]
            lower[force] = s.stance_lower[start:start + d]
            upper[force] = s.stance_upper[start:start + d]
        else:
            lower[force], upper[force] = 0.0, 0.0
        row += d
    # inequalities: the efforts, then each contact's cone
    qp.C[:s.na] = effort
    np.subtract(-s.effort_limit, e, out=qp.l[:s.na])
    np.subtract(s.effort_limit, e, out=qp.u[:s.na])
    row = s.na
    qp.C[row:] = 0.0
    for start, d, cone in zip(s.force_starts, s.force_dims, s.cones, strict=True):
        qp.C[row:row + cone.shape[0], nv + start:nv + start + d] = cone
        qp.l[row:row + cone.shape[0]] = -np.inf
        qp.u[row:row + cone.shape[0]] = 0.0
        row += cone.shape[0]
    if s.joint_bounds.size:
        lower[s.joint_bounds] = np.maximum(lower[s.joint_bounds], t.joint_lower)
        upper[s.joint_bounds] = np.minimum(upper[s.joint_bounds], t.joint_upper)
    return qp


def reference_objective(s: TickStructure, t: TickArrays, ref: Reference,
                        check: ReferenceCheck) -> float | None:
    """The objective at x_ref when the tick's arrays prove it optimal, else None."""
    first = s.nv - s.na
    residual = ref.dynamics[:first].dot(ref.x_ref) + t.nonlinear_effects[:first]
    joint = ((s.joint_bounds, t.joint_lower, t.joint_upper) if s.joint_bounds.size else None)
    return check.objective(tuple(bool(x) for x in t.stance), ref.rows, ref.rhs,
                           ref.row_weights, ref.a_ref, ref.f_ref, ref.tau_ref, residual, joint)


def solve_tick(t: TickArrays, workspace: TickWorkspace) -> TickSolution:
    """The tick's solution from its arrays (see the module docstring)."""
    s = workspace.structure
    tool = tool_acceleration(s, t)
    return solve_from_reference(t, tool, consistent_reference(s, t, tool.acceleration),
                                workspace)


def solve_from_reference(t: TickArrays, tool: ToolMapping, ref: Reference,
                         workspace: TickWorkspace) -> TickSolution:
    """Step 3 of the module docstring, after steps 1 and 2."""
    s = workspace.structure
    start = time.perf_counter()
    objective = reference_objective(s, t, ref, workspace.check)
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
            result = solve_with_shortcuts(qp, ref.x_ref) or workspace.solver.solve(qp)
    path = result.status if result.status in SHORTCUT_PATHS else "qp"
    first = s.nv - s.na
    tau = ref.dynamics[first:].dot(result.x) + t.nonlinear_effects[first:]
    return TickSolution(result, path, tau, tool, ref, assembly)


@dataclass(frozen=True)
class _ConeView:
    """A contact as :class:`ReferenceCheck` reads it (its force entries, cone, bounds)."""

    force_dim: int
    cone: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @property
    def stance_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lower, self.upper

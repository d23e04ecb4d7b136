"""The base class of the QP allocators (``qp_force``, ``qp_dynamics`` in
:mod:`wbc.qp.fixed_base`, ``qp_wbc``) and of your own.

They implement :class:`wbc.allocation.Allocator`. Efforts are those of the actuated
joints, ``tau`` (na,), entering the dynamics as ``S^T tau`` with a selection matrix S
(na, nv); S is the robot's (``Robot.selection``: I on a fixed or rail base) unless
``selection`` is given. ``AllocationResult.tau`` is the actuated efforts (na,).

Every tick fills ``AllocationResult.info`` with ``status`` (str), ``iterations`` (int),
``solve_time_s`` (float, [s]), ``objective`` (float), ``fallback`` (bool), ``solver``, and
the wall times [s] of the tick's ``prepare_time_s`` (per-tick quantities) and
``build_time_s`` (QP assembly; for an allocator that solves its own ticks,
:meth:`QPAllocator.solve_prepared`, all of that call but ``solve_time_s``: ``qp_wbc``'s
references, the reference check and the assembly).

Failure handling (the safe command). A tick fails when the inputs or the assembled QP
are not finite, a term raises, the backend does not report an optimal solution, or its
solution violates a constraint by more than ``feasibility_tol``. The allocator then logs
a warning (logger ``wbc.qp.allocators``), counts it in ``failures``, sets
``info["fallback"] = True`` and returns the paper's mapping restricted to the actuators
and clipped to the limits, ``clip(S J^T F, -limit, limit)`` (what ``jt`` does), or zero
efforts if that command is not finite either.

Returned efforts are clipped to the limits, so ``|tau| <= limit`` holds exactly even when
a backend stops a tolerance outside a bound. ``applied_force`` is the least-squares task
force of the returned efforts, :func:`wbc.allocation.force_from_efforts`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence

import numpy as np

from robots.kinematics import Kinematics, TaskKinematics
from robots.robot import Robot
from wbc.allocation import AllocationResult, force_from_efforts
from wbc.failures import LATER_FAILURES, failure_level
from wbc.qp.formulation import QPFormulation
from wbc.qp.problem import DenseQP, TickContext
from wbc.qp.shortcuts import path_of, solve_with_shortcuts
from wbc.qp.solvers import DEFAULT_SOLVER, QPSolver, SolveResult, make_solver

logger = logging.getLogger(__name__)

class QPAllocator:
    """Base class: a QP on a decision vector, solved once per :meth:`allocate`.

    Subclasses implement :meth:`formulation` (the layout and the terms, built once per
    :meth:`reset`) and usually :meth:`prepare` (per-tick quantities the terms read from
    ``ctx``). The layout must contain a block ``"tau"`` of length na (override
    :meth:`efforts` otherwise).

    Args:
        effort_limit: |tau| limit per actuated joint [N or N m]; None uses the model's
            ``effortLimit`` (inf where unlimited; all inf for the paper's robot).
        solver: backend name, see :func:`wbc.qp.solvers.available_solvers`.
        selection: S (na, nv); None for every joint actuated.
        feasibility_tol: largest accepted constraint violation of a solution.
    """

    name = "qp"
    shortcuts = False
    """Try the exact shortcuts of :mod:`wbc.qp.shortcuts` before the backend (with
    :meth:`reference_solution` as the reference candidate)."""

    def __init__(self, effort_limit: Sequence[float] | np.ndarray | None = None,
                 solver: str = DEFAULT_SOLVER, selection: np.ndarray | None = None,
                 feasibility_tol: float = 1e-4) -> None:
        if effort_limit is not None:
            effort_limit = np.asarray(effort_limit, dtype=float)
            if effort_limit.ndim != 1 or np.isnan(effort_limit).any() or (effort_limit <= 0).any():
                raise ValueError(f"effort_limit must be a 1-D array of positive values, "
                                 f"got {effort_limit!r}")
        self.effort_limit = effort_limit
        self.solver: QPSolver = make_solver(solver)
        self._selection_arg = None if selection is None else np.atleast_2d(selection)
        self.feasibility_tol = float(feasibility_tol)
        self.failures = 0
        """Number of ticks that fell back to the safe command since the last reset."""
        self.last_solution: SolveResult | None = None
        """The backend's result of the latest tick (None if no QP was solved)."""
        self._form: QPFormulation | None = None

    # -- hooks for subclasses ---------------------------------------------------------

    def formulation(self, robot: Robot) -> QPFormulation:
        """Build the layout and the terms (called by :meth:`reset`)."""
        raise NotImplementedError

    def prepare(self, ctx: TickContext) -> None:
        """Compute per-tick quantities into ``ctx`` before the QP is assembled."""

    def efforts(self, x: np.ndarray) -> np.ndarray:
        """Actuated efforts tau (na,) from the QP solution x."""
        return x[self._tau_block]

    def reference_solution(self) -> np.ndarray | None:
        """A candidate optimum of this tick's QP known from :meth:`prepare` (None: none),
        tried first when :attr:`shortcuts` is on."""
        return None

    def solve_prepared(self) -> tuple[SolveResult, DenseQP | None, float] | None:
        """This tick solved by the allocator itself after :meth:`prepare` (e.g. from the
        tick's arrays, without the formulation's terms): the result, the QP it solved
        (None when a shortcut proved the answer without one) and the time spent
        assembling it [s]; None: assemble the formulation."""
        return None

    def blocks(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The decision vector x split into its named blocks (e.g. ``"a"``, ``"tau"``)."""
        assert self._form is not None
        layout = self._form.layout
        return {name: x[layout.slice(name)] for name, _ in layout.blocks}

    @property
    def context(self) -> TickContext:
        """The latest tick's context (its ``extras`` hold the targets the terms used)."""
        return self._ctx

    # -- Allocator protocol -----------------------------------------------------------

    def reset(self, robot: Robot) -> None:
        """Resolve S and the limits for ``robot``, build the formulation, reset the solver."""
        nv = robot.model.nv
        sel = (robot.selection if self._selection_arg is None
               else np.asarray(self._selection_arg, float))
        if sel.shape[1] != nv:
            raise ValueError(f"selection must have {nv} columns, got shape {sel.shape}")
        self.selection = sel
        na = sel.shape[0]
        if self.effort_limit is None:
            limit = robot.effort_limit if self._selection_arg is None else np.full(na, np.inf)
        else:
            limit = self.effort_limit
        if limit.shape != (na,):
            raise ValueError(f"effort_limit needs {na} entries (one per actuated joint), "
                             f"got {limit.shape[0]}")
        self.limit = np.where(np.isfinite(limit), limit, np.inf)
        # |tau| at or above this counts as saturated (a relative 1e-6 below the limit)
        finite = np.isfinite(self.limit)
        self._saturation_level = np.where(
            finite, self.limit - 1e-6 * np.maximum(1.0, np.where(finite, self.limit, 1.0)),
            np.inf)
        self._full_actuation = sel.shape == (nv, nv) and np.array_equal(sel, np.eye(nv))
        self.robot = robot
        self._form = self.formulation(robot)
        self._tau_block = self._form.layout.slice("tau") if any(
            name == "tau" for name, _ in self._form.layout.blocks) else slice(0, 0)
        self._ctx = TickContext(robot=robot, kin=None,  # type: ignore[arg-type]
                                force=np.zeros(robot.task_dim))
        self.solver.reset()
        self.failures = 0

    def allocate(self, force: np.ndarray, kin: Kinematics) -> AllocationResult:
        """Solve this tick's QP; fall back to the safe command on any failure."""
        if self._form is None:
            raise RuntimeError(f"{type(self).__name__}.reset(robot) must be called first")
        ctx = self._ctx
        ctx.kin, ctx.force = kin, np.asarray(force, float)
        self._phase = (0.0, 0.0)
        self._path = "none"
        q, v = kin.q, kin.v
        result: SolveResult | None = None
        self.last_solution = None
        reason = ""
        try:
            if not math.isfinite(ctx.force.dot(ctx.force) + q.dot(q) + v.dot(v)
                                 + np.add.reduce(kin.task.jacobian, axis=None)):
                reason = "non-finite input"  # (one number: NaN and inf propagate into it)
            else:
                result, reason = self._solve_prepared(ctx)
        except Exception as exc:  # a term or backend blew up: never crash a run
            reason = f"exception: {type(exc).__name__}: {exc}"
        if reason:
            return self._fallback(ctx, reason, result)
        assert result is not None
        tau = np.minimum(np.maximum(self.efforts(result.x), -self.limit), self.limit)
        return self._result(kin.task, tau, result, fallback=False)

    def _solve_prepared(self, ctx: TickContext) -> tuple[SolveResult | None, str]:
        """Prepare the tick, then take the first exact path that applies: the optimum
        proved by :meth:`prepare` (no QP assembled), a shortcut on the assembled QP, or
        the solver. Returns the result and a failure reason ("" on success)."""
        assert self._form is not None
        start = time.perf_counter()
        self.prepare(ctx)
        prepared = time.perf_counter()
        own = self.solve_prepared()
        if own is not None:  # the build phase: all of the allocator's own call but the solve
            result, qp, _ = own
            self._phase = (prepared - start,
                           max(time.perf_counter() - prepared - result.solve_time_s, 0.0))
            self._path = path_of(result)
            self.last_solution = result
            return result, self._check_solution(result, qp)
        qp = self._form.build(ctx)
        self._phase = (prepared - start, time.perf_counter() - prepared)
        if not qp.is_finite():
            return None, "non-finite QP data"
        result = solve_with_shortcuts(qp, self.reference_solution()) if self.shortcuts else None
        self._path = "qp" if result is None else result.status
        if result is None:
            result = self.solver.solve(qp)
        self.last_solution = result
        return result, self._check_solution(result, qp)

    def _check_solution(self, result: SolveResult, qp: DenseQP | None) -> str:
        """"" for a usable solution, else the failure reason (a violation beyond
        :attr:`feasibility_tol` also resets the backend's warm start)."""
        if not result.success:
            return result.status
        if qp is not None and qp.max_violation(result.x) > self.feasibility_tol:
            self.solver.reset()
            return f"{result.status} but violation {qp.max_violation(result.x):.2e}"
        return ""

    # -- internals ----------------------------------------------------------------------

    def _result(self, kin: TaskKinematics, tau: np.ndarray, result: SolveResult | None,
                fallback: bool, status: str | None = None) -> AllocationResult:
        generalized = tau if self._full_actuation else self.selection.T.dot(tau)
        saturated = bool((np.abs(tau) >= self._saturation_level).any())
        info = {
            "status": status if status is not None else (result.status if result else "none"),
            "iterations": result.iterations if result else -1,
            "solve_time_s": result.solve_time_s if result else 0.0,
            "objective": result.objective if result and not fallback else float("nan"),
            "fallback": fallback,
            "solver": self.solver.name,
            "prepare_time_s": self._phase[0],
            "build_time_s": self._phase[1],
            "path": self._path,
        }
        applied = self.applied_force(kin, generalized, result, fallback)
        return AllocationResult(tau=tau, applied_force=applied, saturated=saturated, info=info)

    def applied_force(self, kin: TaskKinematics, generalized: np.ndarray,
                      result: SolveResult | None, fallback: bool) -> np.ndarray:
        """The task force [N] the returned efforts realize (told to the L1 layer): the
        least-squares F with J^T F = S^T tau, ``kin.force_map() @ S^T tau`` (an SVD
        least-squares solve where J J^T is singular; subclasses may define it otherwise)."""
        if fallback and not math.isfinite(np.add.reduce(kin.jacobian, axis=None)):
            return np.zeros(kin.jacobian.shape[0])
        try:
            return kin.force_map().dot(generalized)
        except np.linalg.LinAlgError:
            return force_from_efforts(kin.jacobian, generalized)

    def _fallback(self, ctx: TickContext, reason: str,
                  result: SolveResult | None) -> AllocationResult:
        self.failures += 1
        logger.log(failure_level(self.failures),
                   "%s (%s): QP failed (%s); applying clipped J^T F%s", self.name,
                   self.solver.name, reason, LATER_FAILURES)
        command = self.selection @ (ctx.task.jacobian.T @ ctx.force)
        if not np.isfinite(command).all():
            command = np.zeros(self.selection.shape[0])
        tau = np.clip(command, -self.limit, self.limit)
        return self._result(ctx.task, tau, result, fallback=True, status=reason)

"""QP solver backends chosen by name: ``"proxsuite"`` or ``"qpsolvers:<solver>"``.

Every backend solves a :class:`~wbc.qp.problem.DenseQP` and returns a
:class:`SolveResult`; it never raises for a numerical failure (the result says
``success=False``), only for programming errors.

* ``"proxsuite"`` (default) -- one persistent ``proxsuite.proxqp.dense.QP`` per backend
  instance: ``init`` on the first tick, then ``update`` and a warm start from the
  previous result (``WARM_START_WITH_PREVIOUS_RESULT``); native box constraints;
  ``eps_abs = 1e-6``, ``eps_rel = 0`` and ``check_duality_gap = True`` (ProxQP's default
  eps_abs = 1e-3 lets warm starts stop ~1e-3 off an active bound). The status is
  checked every tick. A warm-started solve that fails is retried once from scratch in
  the same tick (``init`` without the previous result): far from the new optimum, e.g.
  when a foot touches down and its forces jump from zero to carrying weight, ProxQP's
  infeasibility test can fire on a feasible QP. Its thresholds (``eps_primal_inf``,
  ``eps_dual_inf``) are :data:`INFEASIBILITY_TOLERANCE` instead of ProxQP's 1e-4: at
  1e-4 it declared feasible whole-body QPs infeasible from scratch too (a B1 + Z1 foot
  touching down on a turn, solved in 6 iterations at 1e-5 and below; a test keeps that
  QP). A failure that survives the cold retry stands, and the next tick starts from
  scratch too. The data reach ProxQP through
  buffers of the backend aligned to 64 bytes: ProxQP's vectorized arithmetic depends in
  its last bits on where its input arrays start, and numpy's allocations start at
  addresses that differ from run to run, so a run would not repeat itself bit for bit.
* ``"qpsolvers:<name>"`` -- a one-shot call of ``qpsolvers.solve_problem`` for any
  installed qpsolvers backend (daqp, quadprog, osqp, proxqp, ...), warm-started with
  the previous solution where the backend uses one. Two-sided inequalities become
  ``G x <= h`` rows (infinite sides dropped).

``solve_time_s`` is the wall-clock time [s] of the backend call including data
transfer (``update`` + ``solve`` for proxsuite; the whole ``solve_problem`` call for
qpsolvers), measured with ``time.perf_counter``. ``iterations`` is -1 when the backend
does not report it (daqp through qpsolvers). ``objective`` is the formulation's task
cost at the returned x (same definition for every backend).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from robots.errors import close_matches
from wbc.errors import AllocatorSpecError
from wbc.qp.problem import DenseQP

DEFAULT_SOLVER = "proxsuite"
INFEASIBILITY_TOLERANCE = 1e-9
"""ProxQP's ``eps_primal_inf`` and ``eps_dual_inf``: how small an infeasibility certificate
must get before a problem is declared infeasible [-] (ProxQP's default, 1e-4, fired on
feasible whole-body QPs; see the module docstring)."""
QPSOLVERS_PREFIX = "qpsolvers:"

# tolerances passed to qpsolvers backends so that they are comparable to proxsuite's
_QPSOLVERS_OPTIONS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-6, "eps_rel": 0.0, "max_iter": 20000},
    "proxqp": {"eps_abs": 1e-6, "eps_rel": 0.0, "check_duality_gap": True},
}


@dataclass(slots=True)
class SolveResult:
    """Outcome of one QP solve (built every tick: treat it as read-only).

    Attributes:
        x: primal solution (NaN-filled when nothing usable came back).
        success: True only if the backend reports an optimal solution and x is finite.
        status: backend status as text (e.g. ``"PROXQP_SOLVED"``, ``"found"``).
        iterations: solver iterations, -1 if the backend does not report them.
        solve_time_s: wall-clock time of the backend call [s].
        objective: task cost at x (NaN if x is not finite).
    """

    x: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    objective: float


@runtime_checkable
class QPSolver(Protocol):
    """A QP backend. ``solve`` may keep state between calls (warm starts)."""

    name: str

    def solve(self, qp: DenseQP) -> SolveResult:
        """Solve ``qp``; never raises for numerical failures."""
        ...

    def reset(self) -> None:
        """Forget warm-start state (called before each run)."""
        ...


def available_solvers() -> list[str]:
    """Names accepted by :func:`make_solver` on this installation."""
    names = []
    try:
        import proxsuite  # noqa: F401

        names.append(DEFAULT_SOLVER)
    except ImportError:  # pragma: no cover - depends on installation
        pass
    try:
        import qpsolvers

        names += [QPSOLVERS_PREFIX + s for s in qpsolvers.available_solvers]
    except ImportError:  # pragma: no cover - depends on installation
        pass
    return names


def make_solver(name: str, **proxsuite_settings: Any) -> QPSolver:
    """The backend called ``name``; raises ``AllocatorSpecError`` listing the valid names.

    ``proxsuite_settings`` are :class:`ProxsuiteSolver`'s keyword arguments (tolerances,
    iteration cap, initial guess), used when ``name`` is ``"proxsuite"``; a qpsolvers
    backend keeps its defaults. The default backend is built without importing qpsolvers
    (0.4 s of a run's start-up), which only an unknown or a qpsolvers name needs."""
    if name == DEFAULT_SOLVER:
        try:
            return ProxsuiteSolver(**proxsuite_settings)
        except ImportError:  # pragma: no cover - depends on installation
            pass  # not installed: the list below says what is
    available = available_solvers()
    if not isinstance(name, str) or name not in available:
        hint = close_matches(name, available) if isinstance(name, str) else ""
        raise AllocatorSpecError("controller.qp_solver", name,
                                 f"unknown QP solver; available: {', '.join(available)}{hint}")
    if name == DEFAULT_SOLVER:
        return ProxsuiteSolver(**proxsuite_settings)
    return QpsolversSolver(name.removeprefix(QPSOLVERS_PREFIX))


def _objective(qp: DenseQP, x: np.ndarray) -> float:
    return qp.objective(x) if math.isfinite(x.sum()) else float("nan")


class ProxsuiteSolver:
    """Persistent, warm-started ProxQP dense solver (see module docstring).

    Args:
        eps_abs: absolute primal/dual residual tolerance.
        eps_rel: relative tolerance (0: purely absolute).
        max_iter: iteration cap; hitting it is a failure.
        check_duality_gap: also require the duality gap below tolerance.
        warm_start: warm-start each tick (from the previous result, or see
            ``initial_guess``).
        initial_guess: ``"previous"`` (``WARM_START_WITH_PREVIOUS_RESULT``) or
            ``"equality"`` (``EQUALITY_CONSTRAINED_INITIAL_GUESS``: each solve starts from
            the equality-constrained optimum, which stops far closer to the optimum when
            the previous result sits near another active set).
    """

    name = DEFAULT_SOLVER

    def __init__(self, eps_abs: float = 1e-6, eps_rel: float = 0.0, max_iter: int = 1000,
                 check_duality_gap: bool = True, warm_start: bool = True,
                 initial_guess: str = "previous") -> None:
        from proxsuite import proxqp

        if initial_guess not in ("previous", "equality"):
            raise ValueError(f"initial_guess must be 'previous' or 'equality', got "
                             f"{initial_guess!r}")
        self.initial_guess = initial_guess
        self._proxqp = proxqp
        self.eps_abs, self.eps_rel, self.max_iter = eps_abs, eps_rel, max_iter
        self.check_duality_gap, self.warm_start = check_duality_gap, warm_start
        self._solver: Any = None
        self._dims: tuple[int, int, int] | None = None
        self._buffers: dict[str, np.ndarray] = {}  # name -> a 64-byte aligned copy
        self.initializations = 0
        """How many times the persistent QP was (re)built; 1 for a clean run."""
        self.cold_retries = 0
        """How many failed warm starts were retried from scratch."""
        self.generation = 0
        """How many times :meth:`reset` was called: a compiled twin that keeps its own
        warm start (:class:`wbc.wholebody.native.CompiledTick`) resets when it changes."""

    def reset(self) -> None:
        """Drop the persistent QP; the next solve calls ``init`` again."""
        self._solver, self._dims = None, None
        self.generation += 1

    def _create(self, qp: DenseQP) -> Any:
        proxqp = self._proxqp
        solver = proxqp.dense.QP(qp.n, qp.n_eq, qp.n_in, True)
        s = solver.settings
        s.eps_abs, s.eps_rel, s.max_iter = self.eps_abs, self.eps_rel, self.max_iter
        s.eps_primal_inf = s.eps_dual_inf = INFEASIBILITY_TOLERANCE
        s.check_duality_gap = self.check_duality_gap
        if self.check_duality_gap:
            s.eps_duality_gap_abs, s.eps_duality_gap_rel = self.eps_abs, 0.0
        guess = proxqp.InitialGuess
        s.initial_guess = (guess.NO_INITIAL_GUESS if not self.warm_start
                           else guess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                           if self.initial_guess == "equality"
                           else guess.WARM_START_WITH_PREVIOUS_RESULT)
        s.verbose = False
        self.initializations += 1
        return solver

    def solve(self, qp: DenseQP) -> SolveResult:
        """``init`` (first tick or after a failure) or ``update``, then ``solve``; a failed
        warm start is retried once cold (see the module docstring)."""
        start = time.perf_counter()
        warm = self.warm_start and self._solver is not None and self._dims == (
            qp.g.shape[0], qp.b.shape[0], qp.l.shape[0])
        result = self._solve(qp, start)
        if not result.success and warm:
            self.cold_retries += 1
            first = result.iterations
            result = self._solve(qp, start)  # _solve reset the solver: this one is cold
            result.iterations += max(first, 0)  # both attempts' iterations; the time spans both
        return result

    def _aligned(self, name: str, array: np.ndarray) -> np.ndarray:
        """``array`` copied into the backend's 64-byte aligned buffer called ``name``."""
        buffer = self._buffers.get(name)
        if buffer is None or buffer.shape != array.shape:
            raw = np.empty(array.size + 8)
            start = (-raw.ctypes.data % 64) // 8
            buffer = self._buffers[name] = raw[start:start + array.size].reshape(array.shape)
        np.copyto(buffer, array)
        return buffer

    def _solve(self, qp: DenseQP, start: float) -> SolveResult:
        n_eq, n_in = qp.b.shape[0], qp.l.shape[0]
        a = self._aligned
        try:
            eq = (a("A", qp.A), a("b", qp.b)) if n_eq else (None, None)
            ineq = (a("C", qp.C), a("l", qp.l), a("u", qp.u)) if n_in else (None, None, None)
            data = (a("H", qp.H), a("g", qp.g), *eq, *ineq, a("lb", qp.lb), a("ub", qp.ub))
            if self._solver is None or self._dims != (qp.g.shape[0], n_eq, n_in):
                self._solver = self._create(qp)
                self._dims = (qp.g.shape[0], n_eq, n_in)
                self._solver.init(*data)
            else:
                self._solver.update(*data)
            self._solver.solve()
        except Exception as exc:  # proxsuite raises on malformed input
            self.reset()
            return SolveResult(np.full(qp.n, np.nan), False, f"exception: {exc}", -1,
                               time.perf_counter() - start, float("nan"))
        elapsed = time.perf_counter() - start
        results = self._solver.results
        x = results.x.copy()
        info = results.info
        status = info.status
        finite = math.isfinite(np.add.reduce(x))
        ok = finite and status == self._proxqp.QPSolverOutput.PROXQP_SOLVED
        if not ok:
            self.reset()  # never warm start from a failed result
        # ProxQP's objValue is 1/2 x^T H x + g^T x of the unscaled problem at x (tested
        # against DenseQP.objective): the formulation's constant completes the task cost
        return SolveResult(x, ok, status.name, info.iter, elapsed,
                           info.objValue + qp.constant if finite else float("nan"))


class QpsolversSolver:
    """One-shot solve through ``qpsolvers.solve_problem`` with backend ``backend``.

    Args:
        backend: a name in ``qpsolvers.available_solvers``.
        options: keyword arguments for the backend (defaults set comparable tolerances
            for osqp and proxqp).
    """

    def __init__(self, backend: str, **options: Any) -> None:
        import qpsolvers

        if backend not in qpsolvers.available_solvers:
            raise ValueError(f"qpsolvers has no installed backend {backend!r}")
        self._qpsolvers = qpsolvers
        self.backend = backend
        self.name = QPSOLVERS_PREFIX + backend
        self.options = {**_QPSOLVERS_OPTIONS.get(backend, {}), **options}
        self._sparse = backend not in qpsolvers.dense_solvers
        self._previous: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous solution (used as ``initvals``)."""
        self._previous = None

    def _problem(self, qp: DenseQP) -> Any:
        g_rows, h_rows = None, None
        if qp.n_in:
            upper, lower = np.isfinite(qp.u), np.isfinite(qp.l)
            if upper.any() or lower.any():
                g_rows = np.vstack([qp.C[upper], -qp.C[lower]])
                h_rows = np.concatenate([qp.u[upper], -qp.l[lower]])
        lb = qp.lb if np.isfinite(qp.lb).any() else None
        ub = qp.ub if np.isfinite(qp.ub).any() else None
        a_eq, b_eq = (qp.A, qp.b) if qp.n_eq else (None, None)
        p_mat = qp.H
        if self._sparse:
            from scipy import sparse

            p_mat = sparse.csc_matrix(p_mat)
            g_rows = None if g_rows is None else sparse.csc_matrix(g_rows)
            a_eq = None if a_eq is None else sparse.csc_matrix(a_eq)
        return self._qpsolvers.Problem(p_mat, qp.g, g_rows, h_rows, a_eq, b_eq, lb, ub)

    def solve(self, qp: DenseQP) -> SolveResult:
        """Build a ``qpsolvers.Problem`` and call ``solve_problem``."""
        start = time.perf_counter()
        try:
            solution = self._qpsolvers.solve_problem(
                self._problem(qp), solver=self.backend, initvals=self._previous,
                **self.options)
        except Exception as exc:  # qpsolvers raises e.g. ProblemError, ValueError
            self.reset()
            return SolveResult(np.full(qp.n, np.nan), False, f"exception: {exc}", -1,
                               time.perf_counter() - start, float("nan"))
        elapsed = time.perf_counter() - start
        x = (np.full(qp.n, np.nan) if solution.x is None
             else np.asarray(solution.x, dtype=float).copy())
        ok = bool(solution.found) and bool(np.isfinite(x).all())
        self._previous = x if ok else None
        return SolveResult(x, ok, "found" if ok else "not found", _iterations(solution.extras),
                           elapsed, _objective(qp, x))


def _iterations(extras: dict) -> int:
    info = extras.get("info")
    for value in (getattr(info, "iter", None), extras.get("iterations")):
        if value is not None:
            return int(np.ravel(value)[0])
    return -1

"""QP allocation layer: tasks and constraints -> one dense QP -> a named solver backend.

Quick map (see each module's docstring for the details):

* :mod:`wbc.qp.problem` -- :class:`VariableLayout`, :class:`TickContext`, the term
  protocols :class:`Task`, :class:`Equality`, :class:`Inequality`, :class:`Bound`, and
  :class:`DenseQP`, one dense QP in preallocated buffers;
* :mod:`wbc.qp.formulation` -- :class:`QPFormulation`, which stacks the terms into one
  :class:`DenseQP`;
* :mod:`wbc.qp.terms` -- built-in terms (end-effector acceleration, realized force,
  dynamics, effort and joint-limit bounds, regularization);
* :mod:`wbc.qp.solvers` -- backends by name (``"proxsuite"``, ``"qpsolvers:<name>"``)
  returning a :class:`SolveResult`;
* :mod:`wbc.qp.allocators` -- :class:`QPAllocator` (the base for your own),
  :class:`QPForceAllocator` (``qp_force``), :class:`QPDynamicsAllocator` (``qp_dynamics``);
* :mod:`wbc.qp.factory` -- :func:`make_qp_allocator`, these by name.

The whole-body ``qp_wbc`` builds on this layer in :mod:`wbc.wholebody`.
"""

from wbc.qp.allocators import QPAllocator
from wbc.qp.factory import QP_ALLOCATORS, make_qp_allocator
from wbc.qp.fixed_base import QPDynamicsAllocator, QPForceAllocator
from wbc.qp.formulation import QPFormulation
from wbc.qp.problem import (
    Bound,
    DenseQP,
    Equality,
    Inequality,
    Task,
    TickContext,
    VariableLayout,
)
from wbc.qp.solvers import (
    DEFAULT_SOLVER,
    ProxsuiteSolver,
    QPSolver,
    QpsolversSolver,
    SolveResult,
    available_solvers,
    make_solver,
)

__all__ = [
    "DEFAULT_SOLVER",
    "QP_ALLOCATORS",
    "Bound",
    "DenseQP",
    "Equality",
    "Inequality",
    "ProxsuiteSolver",
    "QPAllocator",
    "QPDynamicsAllocator",
    "QPForceAllocator",
    "QPFormulation",
    "QPSolver",
    "QpsolversSolver",
    "SolveResult",
    "Task",
    "TickContext",
    "VariableLayout",
    "available_solvers",
    "make_qp_allocator",
    "make_solver",
]

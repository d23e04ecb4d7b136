"""The whole-body QP (``qp_wbc``): tasks and contacts by name on x = [a; f], fed by the
legged layer's plan (:mod:`wbc.legged`).

* :mod:`wbc.wholebody.contacts` -- :class:`Contact`, :class:`PointContact` (3 forces),
  :class:`SurfaceContact` (a 6-D wrench): each owns its forces, motion constraint, cone;
* :mod:`wbc.wholebody.terms` -- the equations of motion as a map of x, the dynamics and
  effort-limit constraints, and the tasks with typed targets;
* :mod:`wbc.wholebody.formulation` -- :class:`WholeBodyFormulation`
  (``add_task``/``add_contact``/``remove_*``/``set_weight``);
* :mod:`wbc.wholebody.arrays`, :mod:`wbc.wholebody.tick` -- the seam: one tick's arrays
  (:class:`TickArrays`, against a run's :class:`TickStructure`) and :func:`solve_tick`,
  the pure function from them to the solution (:mod:`wbc.wholebody.reference_check`
  decides the first shortcut);
* :mod:`wbc.wholebody.allocator` -- :class:`WholeBodyAllocator`, the ``qp_wbc`` allocator.
"""

from wbc.wholebody.allocator import WholeBodyAllocator
from wbc.wholebody.arrays import TickArrays, TickSolution, TickStructure
from wbc.wholebody.contacts import Contact, PointContact, SurfaceContact
from wbc.wholebody.formulation import WholeBodyFormulation, WholeBodyTask
from wbc.wholebody.terms import (
    AccelerationTargetTask,
    EffortTargetTask,
    EquationsOfMotion,
    SwingFootTask,
    ToolAccelerationTask,
    WholeBodyGains,
)
from wbc.wholebody.tick import TickWorkspace, solve_tick

__all__ = [
    "AccelerationTargetTask",
    "Contact",
    "EffortTargetTask",
    "EquationsOfMotion",
    "PointContact",
    "SurfaceContact",
    "SwingFootTask",
    "TickArrays",
    "TickSolution",
    "TickStructure",
    "TickWorkspace",
    "ToolAccelerationTask",
    "WholeBodyAllocator",
    "WholeBodyFormulation",
    "WholeBodyGains",
    "WholeBodyTask",
    "solve_tick",
]

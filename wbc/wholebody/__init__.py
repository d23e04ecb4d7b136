"""The whole-body QP (``qp_wbc``): tasks and contacts by name on x = [a; f], fed by the
legged layer's plan (:mod:`wbc.legged`).

* :mod:`wbc.wholebody.contacts` -- :class:`Contact`, :class:`PointContact` (3 forces),
  :class:`SurfaceContact` (a 6-D wrench): each owns its forces, motion constraint, cone;
* :mod:`wbc.wholebody.terms` -- the equations of motion as a map of x, the dynamics and
  effort-limit constraints, and the tasks with typed targets;
* :mod:`wbc.wholebody.formulation` -- :class:`WholeBodyFormulation`
  (``add_task``/``add_contact``/``remove_*``/``set_weight``);
* :mod:`wbc.wholebody.allocator` -- :class:`WholeBodyAllocator`, the ``qp_wbc`` allocator.
"""

from wbc.wholebody.allocator import WholeBodyAllocator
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

__all__ = [
    "AccelerationTargetTask",
    "Contact",
    "EffortTargetTask",
    "EquationsOfMotion",
    "PointContact",
    "SurfaceContact",
    "SwingFootTask",
    "ToolAccelerationTask",
    "WholeBodyAllocator",
    "WholeBodyFormulation",
    "WholeBodyGains",
    "WholeBodyTask",
]

"""The legged layer: gaits, stepping, swing feet, the trunk reference and its L1 loop, and
the force plan (convex MPC), apart from the whole-body QP.

Each tick :class:`LeggedController` turns the controller model's kinematics into a typed
:class:`LeggedPlan` (stance set, swing-foot accelerations, the trunk's acceleration, the
planned forces) that the whole-body QP (:mod:`wbc.wholebody`) consumes.

* :mod:`wbc.legged.gait` -- contact schedules, Raibert footholds, swing trajectories;
* :mod:`wbc.legged.gait_plan` -- :class:`GaitPlan` (``[gait]``) and its gait switches;
* :mod:`wbc.legged.velocity` -- velocity commands and the trunk path they integrate to;
* :mod:`wbc.legged.stepping` -- the per-run :class:`Stepper`;
* :mod:`wbc.legged.trunk` -- :class:`TrunkSway` (``[trunk]``) and the trunk PD;
* :mod:`wbc.legged.trunk_loop` -- the trunk's L1 loop (``[controller.trunk]``);
* :mod:`wbc.legged.mpc`, :mod:`wbc.legged.force_plan` -- the convex force MPC and its glue;
* :mod:`wbc.legged.plan` -- :class:`LeggedPlan` and :class:`LeggedController`.
"""

from wbc.legged.gait_plan import GaitPlan
from wbc.legged.mpc import MPCSettings
from wbc.legged.plan import ForceCone, LeggedController, LeggedPlan
from wbc.legged.stepping import Stepper
from wbc.legged.trunk import TrunkSway, TrunkTracker
from wbc.legged.trunk_loop import TrunkL1, TrunkLoopGains

__all__ = [
    "ForceCone",
    "GaitPlan",
    "LeggedController",
    "LeggedPlan",
    "MPCSettings",
    "Stepper",
    "TrunkL1",
    "TrunkLoopGains",
    "TrunkSway",
    "TrunkTracker",
]

"""Task-space control and allocation of task forces to joint efforts."""

from wbc.allocation import AllocationResult, Allocator, JacobianTranspose, force_from_efforts
from wbc.task_space import (
    CartesianPD,
    L1Cartesian,
    Reference,
    TaskCommand,
    TaskSpaceController,
)

__all__ = [
    "AllocationResult",
    "Allocator",
    "CartesianPD",
    "JacobianTranspose",
    "L1Cartesian",
    "Reference",
    "TaskCommand",
    "TaskSpaceController",
    "force_from_efforts",
]

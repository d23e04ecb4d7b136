"""The whole-body QP you add to by name: tasks and contacts on x = [a (nv); f].

:class:`WholeBodyFormulation` owns the decision layout, the equations of motion and the
constraints every whole-body QP has (the unactuated rows of the dynamics, the effort
limits, the joint limits as acceleration bounds); tasks and contacts are added, removed
and reweighted by name::

    form = WholeBodyFormulation(robot, effort_limit)
    form.add_contact("FL_foot", PointContact("FL_foot"))
    form.add_task("tool", ToolAccelerationTask(robot.task_dim), weight=1.0)
    form.set_weight("tool", 10.0)

Each contact declares its force dimension (:attr:`~wbc.wholebody.contacts.Contact.force_dim`)
and brings its own motion equality, friction cone, stance bounds and force regularization;
the force block ``"f"`` is the contacts' forces stacked in the order they were added.
A task is any object with ``dim``, ``residual(ctx) -> (A, b)`` (:class:`~wbc.qp.problem.Task`)
and a ``bind(form)`` method that sizes its buffers for the current layout (called again
whenever a contact is added or removed). A task's target is its own attribute.

After a change the next :meth:`build` re-stacks the terms into a new
:class:`~wbc.qp.formulation.QPFormulation` (its buffers are allocated once per structure).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from robots.robot import Robot
from wbc.qp.formulation import QPFormulation
from wbc.qp.problem import DenseQP, TickContext, VariableLayout
from wbc.qp.terms import JointLimitAccelerationBound
from wbc.wholebody.contacts import FORCE_BLOCK, Contact
from wbc.wholebody.terms import (
    EffortLimitInequality,
    EquationsOfMotion,
    UnactuatedDynamicsEquality,
)


@runtime_checkable
class WholeBodyTask(Protocol):
    """A least-squares term of the whole-body QP (see the module docstring)."""

    dim: int

    def bind(self, form: WholeBodyFormulation) -> None:
        """Size the buffers for ``form.layout`` (and read ``form.dynamics`` if needed)."""
        ...

    def residual(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """(A, b), shapes (dim, n) and (dim,)."""
        ...


class WholeBodyFormulation:
    """Tasks and contacts by name on x = [a (nv); f] (see the module docstring).

    Args:
        robot: the controller's model (its actuated joints are the last entries of v).
        effort_limit: |tau| per actuated joint [N, N m] (inf: unlimited).
        joint_limit_horizon: T [s] of the joint-limit acceleration bounds.
    """

    def __init__(self, robot: Robot, effort_limit: np.ndarray,
                 joint_limit_horizon: float = 0.05) -> None:
        self.robot = robot
        self.effort_limit = np.asarray(effort_limit, float)
        self.joint_limit_horizon = float(joint_limit_horizon)
        self._tasks: dict[str, tuple[Any, float | np.ndarray]] = {}
        self._contacts: dict[str, Contact] = {}
        self._stacked: QPFormulation | None = None
        self.revision = 0
        """Counts the changes of structure or weights (a cache built from the formulation
        compares it)."""
        self._bind()

    # -- structure ----------------------------------------------------------------------

    def add_task(self, name: str, task: Any, weight: float | np.ndarray = 1.0) -> Any:
        """Add ``task`` as ``name`` with ``weight`` (scalar or per row, >= 0); returns it."""
        if name in self._tasks:
            raise ValueError(f"the formulation has a task named {name!r} already")
        _check_weight(name, weight, task.dim)
        task.name = name
        task.bind(self)
        self._tasks[name] = (task, weight)
        self._changed()
        return task

    def remove_task(self, name: str) -> None:
        """Remove the task called ``name``."""
        self._task_entry(name)
        del self._tasks[name]
        self._changed()

    def set_weight(self, name: str, weight: float | np.ndarray) -> None:
        """Reweight the task called ``name``."""
        task, _ = self._task_entry(name)
        _check_weight(name, weight, task.dim)
        self._tasks[name] = (task, weight)
        self._changed()

    def task(self, name: str) -> Any:
        """The task called ``name``."""
        return self._task_entry(name)[0]

    def weight(self, name: str) -> float | np.ndarray:
        """The weight of the task called ``name``."""
        return self._task_entry(name)[1]

    @property
    def task_names(self) -> tuple[str, ...]:
        """The tasks' names, in the order they were added."""
        return tuple(self._tasks)

    def add_contact(self, name: str, contact: Contact) -> Contact:
        """Add ``contact`` as ``name`` (its forces go last in block ``"f"``); returns it."""
        if name in self._contacts:
            raise ValueError(f"the formulation has a contact named {name!r} already")
        if contact.force_dim <= 0:
            raise ValueError(f"contact {name!r} declares {contact.force_dim} force entries")
        contact.name = name
        self._contacts[name] = contact
        self._bind()
        return contact

    def remove_contact(self, name: str) -> None:
        """Remove the contact called ``name`` (the force block shrinks)."""
        if name not in self._contacts:
            raise KeyError(f"no contact {name!r}; the formulation has {list(self._contacts)}")
        del self._contacts[name]
        self._bind()

    def contact(self, name: str) -> Contact:
        """The contact called ``name``."""
        return self._contacts[name]

    @property
    def contacts(self) -> tuple[Contact, ...]:
        """The contacts, in the order of their forces in block ``"f"``."""
        return tuple(self._contacts.values())

    # -- per tick -----------------------------------------------------------------------

    def build(self, ctx: TickContext) -> DenseQP:
        """The QP at ``ctx`` (call :meth:`EquationsOfMotion.update` on :attr:`dynamics`
        first: the allocator does it when it computes M and h)."""
        if self._stacked is None:
            self._stacked = self._stack()
        return self._stacked.build(ctx)

    @property
    def joint_limits(self) -> JointLimitAccelerationBound:
        """The joint limits as acceleration bounds (``active`` False without finite limits)."""
        return self._joint_limits

    @property
    def qp(self) -> DenseQP | None:
        """The QP of the latest :meth:`build` (None before the first)."""
        return None if self._stacked is None else self._stacked.qp

    # -- internals ----------------------------------------------------------------------

    def _task_entry(self, name: str) -> tuple[Any, float | np.ndarray]:
        if name not in self._tasks:
            raise KeyError(f"no task {name!r}; the formulation has {list(self._tasks)}")
        return self._tasks[name]

    def _bind(self) -> None:
        """A new layout for the current contacts: rebind the contacts, the dynamics and
        every task."""
        robot = self.robot
        nv = robot.model.nv
        dims = sum(c.force_dim for c in self._contacts.values())
        self.layout = VariableLayout((("a", nv), (FORCE_BLOCK, dims)))
        start = self.layout.slice(FORCE_BLOCK).start
        for i, contact in enumerate(self._contacts.values()):
            contact.bind(self.layout, start, i)
            start += contact.force_dim
        self.dynamics = EquationsOfMotion(self.layout, robot.actuated, self.contacts)
        self._equality = UnactuatedDynamicsEquality(self.dynamics)
        self._effort_limit = EffortLimitInequality(self.dynamics, self.effort_limit)
        self._joint_limits = JointLimitAccelerationBound(self.layout, robot,
                                                         self.joint_limit_horizon)
        for task, _ in self._tasks.values():
            task.bind(self)
        self._changed()

    def _changed(self) -> None:
        self._stacked = None
        self.revision += 1

    def _stack(self) -> QPFormulation:
        """The tasks (in the order added, then the contacts' force regularizations), the
        dynamics and contact equalities, the effort limits and cones, the bounds."""
        contacts = self.contacts
        tasks = []
        for name, (task, weight) in self._tasks.items():
            task.name, task.weight = name, weight
            tasks.append(task)
        tasks += [c.regularization for c in contacts]
        bounds: list = [c.normal for c in contacts]
        if self._joint_limits.active:
            bounds.append(self._joint_limits)
        return QPFormulation(self.layout, tasks,
                             equalities=[self._equality, *(c.motion for c in contacts)],
                             inequalities=[self._effort_limit,
                                           *(c.friction_cone for c in contacts)],
                             bounds=bounds)


def _check_weight(name: str, weight: float | np.ndarray, dim: int) -> None:
    w = np.broadcast_to(np.asarray(weight, float), (dim,))
    if (w < 0).any() or not np.isfinite(w).all():
        raise ValueError(f"task {name!r}: weights must be finite and >= 0, got {weight!r}")

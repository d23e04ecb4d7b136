"""One adaptation period of a run's closed loop as a map of a state vector.

:class:`LoopMap` builds the run's own plant (the contact plant with its feet held for a
legged robot: ``make_plant(..., held=True)``), controller and allocator from a scenario and
steps them as ``scenarios.runner`` does, from a state

    z = [dq (nv, tangent at q0), v (nv), the L1 loops' states ([Xhat; xf] of the tool's,
         then of a legged robot's trunk loop), the efforts queued by an actuator delay]

over N control steps (the loops' common adaptation period; one step for the PD), with the
reference held at the start. :mod:`scenarios.sampled_loop` finds its fixed point and
linearizes it.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import replace

import numpy as np
import pinocchio as pin
import scipy.linalg

from l1.controller import L1AdaptiveController
from robots.plant import PlantState
from scenarios import build, models
from scenarios.config import Scenario
from scenarios.runner import make_plant
from scenarios.validation import split_controller_spec
from wbc.legged.trunk import TrunkSway, trunk_pose, trunk_state
from wbc.qp.solvers import ProxsuiteSolver
from wbc.task_space import Reference

DIFFERENCE_STEP = 1e-6
"""Central-difference step per state entry (rad, rad/s, m, ...)."""
QP_TOLERANCE = 1e-11
"""ProxSuite's eps_abs for the allocator's QPs while the loop is differenced (a run's is
1e-6): where a hold's ticks need the iterative solve, the differences then see the loop,
not the solver's tolerance."""
QP_MAX_ITER = 1000
"""ProxSuite's outer iterations for those solves. A solve to QP_TOLERANCE takes tens; an
infeasible QP (a trial point of the hold's search far from it) is not detected at the
backend's 1e-9 infeasibility tolerance and runs to the cap, with up to ~250 inner
iterations per outer one: 20000 made one such solve on Talos take minutes."""


def _trunk_loop(allocator: object) -> L1AdaptiveController | None:
    """The L1 loop of a legged robot's trunk task in ``allocator`` (``qp_wbc`` with
    ``controller.trunk.adaptive``), or None."""
    trunk = getattr(allocator, "trunk_l1", None)
    return trunk.controller.l1 if trunk is not None else None


class _QPFailed(Exception):
    """An allocator's QP failed on a tick of the loop (its fallback is no smooth map)."""


def _points(robot, q: np.ndarray) -> np.ndarray:
    """The robot's contact frames' world positions at q, stacked (3 per foot) [m]."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return np.concatenate([data.oMf[f].translation for f in robot.contact_frame_ids])


_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _contact_rows(loop: LoopMap, z: np.ndarray) -> np.ndarray:
    """The first-order change of every contact point's position and velocity with the
    state at ``z``: (6 per foot, loop.size); its null space is what
    :meth:`LoopMap.on_contacts` keeps."""
    nv, model, robot = loop.nv, loop.robot.model, loop.robot
    q = pin.integrate(model, loop.q0, z[:nv])
    feet = robot.contact_frame_ids
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    velocity = np.vstack([pin.getFrameJacobian(model, data, f, _LWA)[:3] for f in feet])
    position = np.empty_like(velocity)  # d(foot points)/dz[:nv], z's own coordinates
    for j in range(nv):
        step = np.zeros(nv)
        step[j] = DIFFERENCE_STEP
        position[:, j] = (_points(robot, pin.integrate(model, loop.q0, z[:nv] + step))
                          - _points(robot, pin.integrate(model, loop.q0, z[:nv] - step))
                          ) / (2.0 * DIFFERENCE_STEP)
    rows = np.zeros((2 * len(velocity), loop.size))
    rows[:len(velocity), :nv] = position
    rows[len(velocity):, nv:2 * nv] = velocity
    return rows


class LoopMap:
    """One adaptation period of the run's loop as a map of a state vector (see the module
    docstring). Builds its own plant, controller and allocator from the scenario."""

    def __init__(self, s: Scenario, controller_name: str, delay_steps: int = 0) -> None:
        name, allocator_name = split_controller_spec(controller_name)
        self.robot = models.controller_robot(s)
        if self.robot.floating_base:  # the trunk's reference held at the start pose too
            s = replace(s, trunk=TrunkSway())
        self.q0 = models.initial_configuration(s)
        self.plant = make_plant(s, models.plant_robot(s), self.q0, held=True)
        self.controller = build.task_controller(name, s)
        self.allocator = build.allocator(s, allocator_name, controller=name)
        self.allocator.reset(self.robot)
        solver = getattr(self.allocator, "solver", None)
        self.tightened = isinstance(solver, ProxsuiteSolver)
        """Whether the allocator's QPs are solved to :data:`QP_TOLERANCE` here."""
        if self.tightened:  # before its first tick (the compiled tick copies the settings)
            solver.eps_abs, solver.max_iter = QP_TOLERANCE, QP_MAX_ITER
        self.dt = s.controller.control_period
        self.delay = int(delay_steps)
        model = self.robot.model
        self.nv, self.na = model.nv, self.robot.na
        kin = self.robot.kinematics(self.q0, np.zeros(self.nv))
        self.controller.reset(kin.task.state)
        start = kin.task.position.copy()
        self.reference = Reference(start, np.zeros_like(start))
        self.solver_ticks = 0
        self.last_tau = np.zeros(self.na)
        # one tick at the start builds what the allocator makes at a run's first (its
        # posture at q0, a legged robot's trunk loop); the state below overrides its effect
        self.controller.observe_applied(self.allocator.allocate(
            self.controller.command(kin.task.state, self.reference).force, kin).applied_force)
        self.loops: list[L1AdaptiveController] = [
            loop for loop in (getattr(self.controller, "l1", None), _trunk_loop(self.allocator))
            if loop is not None]
        """The L1 loops whose states z carries: the tool's, then the trunk's."""
        self.steps = math.lcm(*(loop.design.steps_per_adaptation for loop in self.loops)) \
            if self.loops else 1
        self.n_loop = sum(loop.loop_state().size for loop in self.loops)
        self.size = 2 * self.nv + self.n_loop + self.delay * self.na

    def initial(self) -> np.ndarray:
        """The run's start: at rest at q0, the loops reset there, no effort queued."""
        z = np.zeros(self.size)
        z[2 * self.nv:2 * self.nv + self.n_loop] = self._start_loops
        return z

    @property
    def _start_loops(self) -> np.ndarray:
        """The loops' states at the start (each reset at the start's measurement)."""
        if not self.loops:
            return np.zeros(0)
        kin = self.robot.kinematics(self.q0, np.zeros(self.nv))
        parts = []
        for loop in self.loops:
            x0 = kin.task.state if loop is getattr(self.controller, "l1", None) else \
                trunk_state(trunk_pose(self.q0), np.zeros(self.nv))
            parts.append(np.concatenate([x0, np.zeros(loop.loop_state().size - x0.size)]))
        return np.concatenate(parts)

    def _set_loops(self, state: np.ndarray) -> None:
        start = 0
        for loop in self.loops:
            size = loop.loop_state().size
            loop.set_loop_state(state[start:start + size])
            start += size

    def _loop_states(self) -> np.ndarray:
        return np.concatenate([loop.loop_state() for loop in self.loops]) if self.loops \
            else np.zeros(0)

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Phi(z): N control steps from state z (NaN where they fail numerically or a QP
        fails: a search's trial point far from the hold; quietly, as the search moves on)."""
        silenced = logging.root.manager.disable
        logging.disable(max(silenced, logging.WARNING))  # (the allocators' QP failures)
        try:
            with np.errstate(all="ignore"):
                return self._period(z)
        except (FloatingPointError, np.linalg.LinAlgError, _QPFailed):
            return np.full(self.size, np.nan)
        finally:
            logging.disable(silenced)

    def _period(self, z: np.ndarray) -> np.ndarray:
        nv, na = self.nv, self.na
        model = self.robot.model
        q = pin.integrate(model, self.q0, z[:nv])
        self.plant.state = PlantState(q, z[nv:2 * nv].copy(), 0.0)
        self._set_loops(z[2 * nv:2 * nv + self.n_loop])
        queue = deque(z[2 * nv + self.n_loop:].reshape(self.delay, na)) if self.delay else None
        for i in range(self.steps):
            state = self.plant.state
            kin = self.robot.kinematics(state.q, state.v, i * self.dt)
            cmd = self.controller.command(kin.task.state, self.reference)
            result = self.allocator.allocate(cmd.force, kin)
            self.controller.observe_applied(result.applied_force)
            info = result.info or {}
            if info.get("fallback"):
                raise _QPFailed
            if info.get("path") == "qp":
                self.solver_ticks += 1
            tau = result.tau
            if queue is not None:
                queue.append(tau)
                tau = queue.popleft()
            self.last_tau = np.asarray(tau, float)
            self.plant.step(tau, self.dt)
        state = self.plant.state
        out = np.empty(self.size)
        out[:nv] = pin.difference(model, self.q0, state.q)
        out[nv:2 * nv] = state.v
        out[2 * nv:2 * nv + self.n_loop] = self._loop_states()
        if queue is not None:
            out[2 * nv + self.n_loop:] = np.concatenate(list(queue))
        return out

    def on_contacts(self, z: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """``psi`` restricted to the states at ``z`` whose feet stay where they stand (the
        positions' and velocities' first-order change of every contact point zero), in an
        orthonormal basis of them. The contacts hold that subspace: a foot displaced
        along the ground would stand where it is displaced to (a neutral direction,
        eigenvalue 1, of another hold), one pressed into it or lifted off is pushed
        back, neither a mode of the loop."""
        basis = self.contact_basis(z)
        return basis.T.dot(psi).dot(basis)

    def contact_basis(self, z: np.ndarray) -> np.ndarray:
        """An orthonormal basis (size, m) of the states at ``z`` that keep every foot where
        it stands (:meth:`on_contacts`)."""
        return scipy.linalg.null_space(_contact_rows(self, z))

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """dPhi/dz at z by central differences."""
        out = np.empty((self.size, self.size))
        for j in range(self.size):
            step = np.zeros(self.size)
            step[j] = DIFFERENCE_STEP
            out[:, j] = (self(z + step) - self(z - step)) / (2.0 * DIFFERENCE_STEP)
        return out

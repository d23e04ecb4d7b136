"""Floating-base plant with unilateral frictional point contacts on the ground.

The ground is z = 0 unless a :class:`robots.terrain.Ground` is given (a slope, bumps,
steps): then each contact point is the sphere's point nearest the ground, its gap the
distance along the ground's normal there, and its friction cone lies in the ground's
contact frame (:meth:`~robots.terrain.Ground.frame`; section "Terrain" below).

The default contact plant, built on Pinocchio 4.1's own frictional constraint machinery
(``PointContactConstraintModel``, ``ConstraintCholeskyDecomposition``, the ADMM or PGS
conic solvers). :mod:`robots.mujoco_plant` is the independent check on MuJoCo; both
satisfy :class:`ContactPlantProtocol` and report contacts as a :class:`ContactReport`.

Contact point. Each foot of the B1 carries a collision sphere of radius 0.04 m centred on
the foot frame origin (``<collision><sphere radius="0.04"/>`` of link ``FL_foot`` ...).
The contact point is the lowest point of that sphere: ``p_c = p_foot - r e_z`` (world
frame), attached to the foot body. It is re-anchored every time step, so the foot rolls
on the ground like a sphere (no rolling resistance) and slips only when the Coulomb cone
binds. MuJoCo does exactly this with a sphere geom of the same radius. ``foot_radius=0``
makes the foot frame origin the contact point (a point foot) in both plants.

Time stepping (per internal step h, efforts held constant): velocity-level, impulse based
(Moreau-Jean / Anitescu-like), solving the nonlinear complementarity problem with the
De Saxce correction on the Coulomb cone (``settings.solve_ncp = True``):

    v_free = v + h ABA(q, v, tau, f_push)                 (semi-implicit Euler)
    sigma  = G lambda + g,   g = J v_free + gap term,     G = J M^-1 J^T (Delassus)
    lambda in K_mu,  sigma + mu |sigma_t| e_z in K_mu^*,  lambda . (...) = 0
    v+ = v_free + M^-1 J^T lambda,   q+ = integrate(q, h v+)

J maps v to the world-frame velocity of the four contact points (3 rows each; normal
last). All four contacts are always in the problem: the gap term, +z/h for a point above
the ground (it may approach by at most its distance in one step, so contacts are
predictive and inelastic) and +beta z/h for a penetrating one (Baumgarte-like, beta =
0.2), makes a contact that is not needed carry exactly zero force, i.e. the foot lifts.
Only the feet touch the ground: trunk, knees and arm do not collide with anything.

Terrain. On a :class:`~robots.terrain.Ground` that is not flat, the sphere centre c's
nearest ground point p* (normal n, distance d along n) gives the contact point c - r n,
the gap d - r, and the constraint's frame ``joint1_placement`` = the ground's contact
frame at p* (columns t1, t2, n): Pinocchio then expresses the contact point's velocity,
the impulse and the Coulomb cone in that frame (normal last, as on flat ground). The
report gives forces in world axes and the normal and tangential parts in the ground's.

Solvers: ``ADMMConstraintSolver`` on the ``DelassusOperatorCholeskyExpression`` of a
``ConstraintCholeskyDecomposition`` (default), warm-started with the previous impulses;
or ``PGSConstraintSolver`` on a ``DelassusOperatorDense``: in pin 4.1.0 PGS on the
Cholesky expression reports convergence with wrong impulses (about half the weight and
penetrating velocities on a standing robot), so the dense matrix is formed for it.
``"sticking"`` holds every contact instead: sigma = 0, the linear system G lambda = -g
solved densely. It is the problem's exact solution whenever every contact sticks strictly
inside its cone (then the complementarity conditions say only sigma = 0), and, unlike an
iterative conic solve, a smooth function of the state: the plant the closed-loop check
differences (``scenarios/sampled_loop.py``). A step whose impulses would pull on the
ground or leave a cone counts in ``cone_exits`` (the sticking model then no longer is the
contact problem's solution).

Compiled step. Where the extension carries it (:mod:`robots.compiled_contact`) and the
run allows it (the ADMM solver, joints the extension rebuilds), each internal step is one
compiled call (two on a shaped ground, around the ground's query in Python) running the
same Pinocchio algorithms in the same order; :attr:`ContactPlant.step_path` names the
path. The Python path below is the reference: the two agree to rounding (1e-10 step by
step, 1e-8 over walking runs, tested), and ``compiled_step=False`` or
``L1WBC_TICK=python`` keeps it.

Units: SI (m, s, kg, N, N m). Pinocchio's free-flyer convention throughout:
q = [x, y, z, qx, qy, qz, qw, joints...], v = [linear, angular] of the root joint in
its LOCAL frame, then joint rates.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from robots import compiled_contact
from robots.contact_base import (
    CONTACT_FORCE_THRESHOLD,
    ContactPlantBase,
    ContactPlantProtocol,
    ContactReport,
    PushForce,
)
from robots.library import FEET
from robots.plant import PlantState
from robots.terrain import Ground, frame_of_normal

__all__ = ["CONTACT_FORCE_THRESHOLD", "FOOT_FRAMES", "FOOT_RADIUS", "ContactPlant",
           "ContactPlantBase", "ContactPlantProtocol", "ContactReport", "LeggedRobot",
           "PushForce", "contact_points", "load_b1z1"]

FOOT_FRAMES = FEET
"""The B1's feet (:data:`robots.library.FEET`)."""
FOOT_RADIUS = 0.04
"""Radius [m] of the B1's foot collision spheres (URDF)."""


@dataclass(frozen=True)
class LeggedRobot:
    """A reduced free-flyer model standing on the ground, with what the plants need.

    Attributes:
        model: Pinocchio model (free flyer, locked joints removed).
        q0: configuration with the contact points on z = 0 [m, rad].
        contact_frames: foot frame names.
        effort_limit: (na,) limits [N m] of the actuated joints.
        actuated: (na,) indices into v of the actuated joints.
        urdf: the URDF the model came from.
        locked_joints: joints held rigid, name -> angle [rad].
        foot_radius: contact sphere radius [m].
    """

    model: pin.Model
    q0: np.ndarray
    contact_frames: tuple[str, ...]
    effort_limit: np.ndarray
    actuated: np.ndarray
    urdf: Path
    locked_joints: Mapping[str, float]
    foot_radius: float


def contact_points(model: pin.Model, data: pin.Data, frame_ids: Sequence[int],
                   radius: float) -> np.ndarray:
    """World positions (n, 3) [m] of the lowest sphere points; needs data.oMf updated."""
    return np.array([data.oMf[f].translation for f in frame_ids]) - [0.0, 0.0, radius]


def load_b1z1(keyframe: str = "standing_with_arm_up",
              foot_radius: float = FOOT_RADIUS) -> LeggedRobot:
    """B1 + Z1 of :data:`robots.library.PRESETS` (gripper locked, no object), standing with
    the lowest points of its foot spheres of ``foot_radius`` on the ground."""
    from robots.library import PRESETS
    from robots.urdf import build_urdf_robot, load_model, resolve
    from robots.urdf import keyframe as reference

    spec = replace(PRESETS["b1z1"], keyframe=keyframe)
    robot, q0 = build_urdf_robot(spec, object_mass=0.0)  # foot frame origins on z = 0
    q0 = q0.copy()
    q0[2] += foot_radius
    full = load_model(spec)
    q_full = reference(full, spec)
    locked = {name: float(q_full[full.idx_qs[full.getJointId(name)]])
              for name in spec.locked_joints}
    return LeggedRobot(robot.model, q0, tuple(spec.contact_frames), robot.effort_limit,
                       robot.actuated.copy(), resolve(spec.urdf, "robot.urdf"), locked,
                       foot_radius)


HOLD_RCOND = 1e-9
"""Singular values of the Delassus matrix G below this fraction of its largest count as
zero in a held step of contacts that share a body (G's rank-deficient directions: a
rigid sole's internal forces; Pinocchio regularizes them to about 1e-12)."""


class ContactPlant(ContactPlantBase):
    """Pinocchio 4.1 frictional contact plant (ADMM by default, or PGS).

    Args:
        model: reduced free-flyer model (its masses are the true ones).
        contact_frames: frames at the foot sphere centres.
        q0, v0: initial state (Pinocchio conventions; v0 None = rest).
        mu: Coulomb friction coefficient.
        effort_limit: (na,) [N m]; default the model's limits of the actuated joints.
        actuated: (na,) indices into v; default all after the free flyer.
        push: world-frame force [N] at the root joint origin as a function of t [s].
        timestep: internal step h [s]. Against a 0.1 ms run, after 0.5 s of swaying or of
            sliding under a push: 0.5 ms is within 0.04 / 0.13 mm (trunk position),
            1 ms within 0.08 / 0.3 mm at half the cost.
        foot_radius: contact sphere radius [m] (0: the frame origin is the contact point).
        solver: ``"admm"`` (default), ``"pgs"``, or ``"sticking"`` (every contact held;
            see the module docstring).
        tolerance: solver feasibility/complementarity tolerance [m/s, N s].
        baumgarte: fraction of a penetration corrected per step.
        ground: the ground's shape (None, or a flat one: the plane z = 0).
        compiled_step: run the internal steps compiled where the run allows it (module
            docstring, "Compiled step"); False keeps the Python path.
    """

    def __init__(self, model: pin.Model, contact_frames: Sequence[str], q0: np.ndarray,
                 v0: np.ndarray | None = None, mu: float = 0.7,
                 effort_limit: np.ndarray | None = None, actuated: np.ndarray | None = None,
                 push: PushForce | None = None, timestep: float = 5e-4,
                 foot_radius: float = FOOT_RADIUS, solver: str = "admm",
                 tolerance: float = 1e-9, baumgarte: float = 0.2,
                 ground: Ground | None = None, compiled_step: bool = True) -> None:
        super().__init__(model, contact_frames, q0, v0, mu, effort_limit, actuated, push,
                         timestep, foot_radius, ground)
        if solver not in ("admm", "pgs", "sticking"):
            raise ValueError(f"solver must be 'admm', 'pgs' or 'sticking', got {solver!r}")
        self.data = model.createData()
        self.baumgarte = float(baumgarte)
        self._joints = [model.frames[f].parentJoint for f in self.frame_ids]
        self._redundant = len(set(self._joints)) < len(self._joints)
        """Whether two contact points share a body (a sole's corners): their rows of the
        constraint Jacobian are dependent (a rigid body has 6 degrees of freedom, four
        corners 12 rows), so G is singular and the held impulses are not unique."""
        self._offsets = [model.frames[f].placement.translation.copy() for f in self.frame_ids]
        self._cmodels = pin.StdVec_ConstraintModel()
        for j in self._joints:
            # joint1 = universe (the ground), joint2 = the foot's joint: the constraint
            # velocity is the world-frame velocity of the point on the foot.
            pcm = pin.PointContactConstraintModel(model, 0, pin.SE3.Identity(), j,
                                                  pin.SE3.Identity())
            pcm.setFriction(self.mu)
            self._cmodels.append(pin.ConstraintModel(pcm))
        self._points = [cm.extract() for cm in self._cmodels]  # references, not copies
        self._cdatas = pin.StdVec_ConstraintData()
        for cm in self._cmodels:
            self._cdatas.append(cm.createData())
        self._chol = pin.ConstraintCholeskyDecomposition(model, self.data, self._cmodels,
                                                         self._cdatas)
        size = 3 * len(self._joints)
        self.solver_name = solver
        self.cone_exits = 0
        """Steps of the ``"sticking"`` solver whose impulses pull or leave a cone."""
        if solver == "sticking":
            self._solver = self._settings = self._result = None
        elif solver == "admm":
            self._solver = pin.ADMMConstraintSolver(size)
            self._settings = pin.ADMMSolverSettings()
            self._result = pin.ADMMSolverResult()
        else:
            self._solver = pin.PGSConstraintSolver(size)
            self._settings = pin.PGSSolverSettings()
            self._result = pin.PGSSolverResult()
        s = self._settings
        if s is not None:
            s.absolute_feasibility_tol = s.relative_feasibility_tol = tolerance
            s.absolute_complementarity_tol = s.relative_complementarity_tol = tolerance
            s.solve_ncp = True
        self._impulse = np.zeros(size)
        self.solver_failures = 0
        self.solver_iterations = 0
        self._fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            self._fext.append(pin.Force.Zero())
        self._tau = np.zeros(model.nv)
        self._compiled = None
        if compiled_step and solver == "admm" and compiled_contact.usable(model):
            self._compiled = compiled_contact.CompiledContactStep(
                model, self._joints, self._offsets, self.mu, self.foot_radius,
                self.timestep, self.baumgarte, tolerance)
        self.step_path = "python" if self._compiled is None else "compiled"
        """Which path runs the internal steps: ``"compiled"`` or ``"python"``."""

    def step(self, tau: np.ndarray, dt: float) -> PlantState:
        """Advance by dt [s] with actuated efforts tau (na,) [N m], clipped to the limits."""
        n = self._substeps(dt)
        self._tau[self.actuated] = self._clip(tau)
        q, v, t = self.state.q, self.state.v, self.state.t
        substep = self._substep if self._compiled is None else self._compiled_substep
        for _ in range(n):
            q, v = substep(q, v, t)
            t += self.timestep
        self.state = PlantState(q, v, t)
        return self.state

    def _substep(self, q: np.ndarray, v: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        model, data, h = self.model, self.data, self.timestep
        fext = None
        if self.push is not None:
            rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
            self._fext[1] = pin.Force(rot.T @ np.asarray(self.push(t), float), np.zeros(3))
            fext = self._fext
        pin.crba(model, data, q, pin.Convention.WORLD)  # M(q) and data.oMi
        if self.ground is None:
            points = np.empty((len(self._joints), 3))
            placements, radius = data.oMi, self.foot_radius
            for i, (j, off, pcm) in enumerate(zip(self._joints, self._offsets, self._points,
                                                  strict=True)):
                oMj = placements[j]
                rot = oMj.rotation
                local = off - radius * rot[2]  # rot^T (-r e_z) = -r (row 2 of rot)
                pcm.joint2_placement.translation = local
                points[i] = oMj.translation + rot @ local
            gap, frames = points[:, 2], None
        else:
            points, gap, frames = self._place_on_ground(data)
        for cm, cd in zip(self._cmodels, self._cdatas, strict=True):
            cm.calc(model, data, cd)
        self._chol.compute(model, data, self._cmodels, self._cdatas, 1e-12)
        jac = pin.getConstraintsJacobian(model, data, self._cmodels, self._cdatas)
        args = (model, data, q, v, self._tau) + ((fext,) if fext is not None else ())
        v_free = v + h * pin.aba(*args)
        g = jac @ v_free
        g[2::3] += np.where(gap > 0.0, gap, self.baumgarte * gap) / h
        if self.solver_name == "sticking":
            impulse = self._stick(g)
        else:
            impulse = self._solve_ncp(g)
        self._accept(impulse, t)
        tau_c = self._tau + jac.T @ (impulse / h)
        args = (model, data, q, v, tau_c) + ((fext,) if fext is not None else ())
        v_next = v + h * pin.aba(*args)
        q_next = pin.integrate(model, q, h * v_next)
        sigma = jac @ v_next
        self._record(impulse, points, sigma.reshape(-1, 3)[:, :2], frames)
        return q_next, v_next

    def _compiled_substep(self, q: np.ndarray, v: np.ndarray,
                          t: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_substep` compiled (the ADMM solver): one call on flat ground, two
        around the ground's query on a shaped one."""
        push = None if self.push is None else np.asarray(self.push(t), float)
        frames = None
        if self.ground is None:
            result = self._compiled.substep(q, v, self._tau, push, self._impulse)
        else:
            result, frames = self._compiled.substep_on_ground(q, v, self._tau, push,
                                                              self._impulse, self.ground)
        self.solver_failures += not result.converged
        self.solver_iterations = result.iterations
        self._accept(result.impulse, t)
        self._record(result.impulse, result.points, result.tangent, frames)
        return result.q, result.v

    def _accept(self, impulse: np.ndarray, t: float) -> None:
        """Keep a step's impulses (3 n,) [N s] as the next warm start, or stop the run
        at time t [s] if they are not finite."""
        if not math.isfinite(np.add.reduce(impulse)):  # (NaN and inf propagate into it)
            raise FloatingPointError(f"contact solver returned non-finite impulses at t={t}")
        self._impulse = impulse

    def _record(self, impulse: np.ndarray, points: np.ndarray, tangent: np.ndarray,
                frames: np.ndarray | None) -> None:
        """Log a step: its impulses (3 n,) [N s] in the contact frames' axes (``frames``
        (n, 3, 3); None: the world's), the contact points (n, 3) [m] and their tangential
        velocities (n, 2) [m/s]."""
        force = impulse.reshape(-1, 3) / self.timestep
        if frames is not None:
            force = np.einsum("nij,nj->ni", frames, force)  # the ground's axes -> world
        self._log.update(force, points, tangent, self.timestep, frames)

    def _solve_ncp(self, g: np.ndarray) -> np.ndarray:
        """The contact impulses of the conic problem with free velocity term ``g``."""
        if self.solver_name == "admm":
            delassus = self._chol.getDelassusOperatorCholeskyExpression()
        else:  # PGS needs the dense Delassus matrix (it is wrong on the Cholesky expression)
            delassus = pin.DelassusOperatorDense(
                self._chol.getDelassusOperatorCholeskyExpression().matrix())
        self._result.setConstraintImpulseGuess(self._impulse)
        ok = self._solver.solve(delassus, g, self._cmodels, self._cdatas, self._settings,
                                self._result)
        self.solver_failures += not ok
        self.solver_iterations = self._result.iterations
        return self._result.retrieveConstraintImpulses()

    def _stick(self, g: np.ndarray) -> np.ndarray:
        """The impulses that hold every contact (G lambda = -g), counting a step whose
        impulses pull on the ground or leave a friction cone in :attr:`cone_exits`. Where
        points share a body (a sole's corners), G is singular and the impulses are the
        least-norm least-squares ones (the motion they give is unique)."""
        delassus = self._chol.getDelassusOperatorCholeskyExpression().matrix()
        if self._redundant:
            impulse = np.linalg.lstsq(delassus, -g, rcond=HOLD_RCOND)[0]
        else:
            impulse = np.linalg.solve(delassus, -g)
        parts = impulse.reshape(-1, 3)
        if (parts[:, 2] < 0.0).any() or (np.hypot(parts[:, 0], parts[:, 1])
                                         > self.mu * parts[:, 2]).any():
            self.cone_exits += 1
        return impulse

    def _place_on_ground(self, data: pin.Data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each contact on a shaped ground (module docstring, "Terrain"): (contact points
        (n, 3) [m], gaps (n,) [m], the ground's contact frames (n, 3, 3)); sets the
        constraints' placements."""
        oMjs = [data.oMi[j] for j in self._joints]
        centres = np.array([m.translation + m.rotation @ off
                            for m, off in zip(oMjs, self._offsets, strict=True)])
        nearest, normals, distance = self.ground.closest_point(centres)
        frames = frame_of_normal(normals)
        points = centres - self.foot_radius * normals
        for i, (oMj, off, pcm) in enumerate(zip(oMjs, self._offsets, self._points,
                                                strict=True)):
            pcm.joint1_placement = pin.SE3(frames[i], nearest[i])
            pcm.joint2_placement.translation = off - self.foot_radius * (oMj.rotation.T
                                                                         @ normals[i])
        return points, distance - self.foot_radius, frames

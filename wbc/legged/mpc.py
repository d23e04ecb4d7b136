"""Convex MPC of a legged robot's ground reaction forces on a single rigid body.

The trunk and everything it carries is one rigid body of mass m and centroidal inertia I
(world axes), pushed by point-foot forces f_i at positions r_i relative to its centre of
mass. With small roll and pitch and the yaw psi held over the horizon (the convex model of
Di Carlo et al., "Dynamic locomotion in the MIT Cheetah 3 through convex model-predictive
control", IROS 2018), the state::

    x = [Theta (roll, pitch, yaw) [rad]; p (CoM, world) [m]; omega (world) [rad/s];
         pdot [m/s]]                                                   (12,)

evolves linearly in the forces u = [f_1; ...; f_nf] (world frame [N]) over a step of
length dt with the forces held::

    omega+ = omega + dt I^-1 (sum r_i x f_i + M_d)
    Theta+ = Theta + dt Rz^T omega + dt^2 / 2 Rz^T I^-1 (sum r_i x f_i + M_d)
    pdot+  = pdot + dt (sum f_i / m + g + F_d / m)
    p+     = p + dt pdot + dt^2 / 2 (sum f_i / m + g + F_d / m)

(the exact discretization of these double integrators; ``(F_d, M_d)`` is a known constant
wrench on the body, e.g. an adaptive loop's command against an unknown load). Over N steps
the predicted states are affine in the stacked forces, X = Gamma U + x_free, and
:class:`ConvexMPC` solves, with the solver layer's ProxSuite backend (dense, warm-started
from the previous plan, :data:`MPC_SOLVER_SETTINGS`)::

    min_U  sum_k (x_k - x_ref,k)^T Q (x_k - x_ref,k) + alpha |U - U_nom|^2
    s.t.   |f_x|, |f_y| <= mu / sqrt(2) f_z,  f_min <= f_z <= f_max   (stance at step k)
           f = 0                                                      (swing at step k)

where U_nom shares the body's weight equally among each step's stance feet (so that
standing at the reference, the plan is exactly the static split). On shaped ground each
foot's force is a variable in the ground's contact frame under it, f = R f_local (columns
t1, t2, n): the pyramid and the bounds above then hold along the ground's normal, and
the plan's forces are turned back to world axes. The contact schedule
and the foot positions over the horizon are inputs: the gait layer
knows them (:mod:`wbc.legged.force_plan` builds them).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from robots.errors import ConfigError
from wbc.qp.problem import DenseQP
from wbc.qp.solvers import DEFAULT_SOLVER, make_solver

GRAVITY = np.array([0.0, 0.0, -9.81])
"""[m/s^2], world frame."""
MPC_SOLVER_SETTINGS = {"eps_abs": 1e-6, "eps_rel": 0.0, "max_iter": 10000,
                       "check_duality_gap": False, "initial_guess": "previous"}
"""ProxSuite settings of the MPC's solve: the primal and dual residuals within 1e-6 [N],
ProxSuite's own iteration cap, a warm start from the previous plan."""
MAX_WEIGHT = 1e6
"""Largest weight of the MPC's cost [its unit]: beyond it the QP's scaling is lost."""


@dataclass(frozen=True)
class MPCSettings:
    """``[gait.mpc]``: the force planner of a walking ``qp_wbc``.

    Attributes:
        enabled: plan the stance forces with the convex MPC (false: the least-norm split
            of the trunk's wrench over the stance feet, at each tick).
        horizon: N, number of steps [-].
        step: dt of one step, also the replanning period [s].
        tracking_weight: weight of the whole-body QP's force task towards the plan
            [1/N^2] (replaces ``controller.wbc.force_weight`` while the MPC is on).
        orientation_weight: Q on roll, pitch, yaw [1/rad^2].
        position_weight: Q on the CoM position x, y, z [1/m^2].
        angular_velocity_weight: Q on omega [s^2/rad^2].
        velocity_weight: Q on the CoM velocity [s^2/m^2].
        force_weight: alpha, on every planned force's distance to the equal share of
            the weight [1/N^2].
        latency: L, control ticks from the state a plan is computed from to the tick it
            is applied at [-] (0: applied at the tick it is computed from). After a
            stance change the current plan's step for the new stance serves until the
            new plan arrives. L dt must stay below ``step``.
        worker: solve in a worker process, on another core, while the tick goes on
            (false: in the tick's own thread; the plans are the same either way).
    """

    enabled: bool = False
    horizon: int = 10
    step: float = 0.025
    tracking_weight: float = 1e-3
    orientation_weight: list[float] = field(default_factory=lambda: [20.0, 20.0, 5.0])
    position_weight: list[float] = field(default_factory=lambda: [0.0, 50.0, 100.0])
    angular_velocity_weight: list[float] = field(default_factory=lambda: [1.0, 1.0, 0.2])
    velocity_weight: list[float] = field(default_factory=lambda: [2.0, 2.0, 0.5])
    force_weight: float = 1e-6
    latency: int = 5
    worker: bool = True

    def check(self) -> None:
        """Refuse settings the planner cannot use (ConfigError naming the key)."""
        if not 1 <= self.horizon <= 40:
            raise ConfigError("gait.mpc.horizon", self.horizon, "must lie in [1, 40] steps")
        if not 0.005 <= self.step <= 0.1:
            raise ConfigError("gait.mpc.step", self.step, "must lie in [0.005, 0.1] s")
        if isinstance(self.latency, bool) or not isinstance(self.latency, int) \
                or not 0 <= self.latency <= 100:
            raise ConfigError("gait.mpc.latency", self.latency,
                              "must be a whole number of control ticks in [0, 100]")
        if not isinstance(self.worker, bool):
            raise ConfigError("gait.mpc.worker", self.worker, "must be true or false")
        for name in ("tracking_weight", "force_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value <= MAX_WEIGHT):
                raise ConfigError(f"gait.mpc.{name}", value,
                                  f"must lie in (0, {MAX_WEIGHT:g}]")
        for name in ("orientation_weight", "position_weight", "angular_velocity_weight",
                     "velocity_weight"):
            value = getattr(self, name)
            array = np.asarray(value, dtype=float)
            if array.shape != (3,) or not np.isfinite(array).all() or (array < 0.0).any() \
                    or (array > MAX_WEIGHT).any():
                raise ConfigError(f"gait.mpc.{name}", value,
                                  f"must be 3 numbers in [0, {MAX_WEIGHT:g}] (x, y, z or "
                                  "roll, pitch, yaw)")

    @property
    def state_weight(self) -> np.ndarray:
        """Q's diagonal (12,) in the state order [Theta, p, omega, pdot]."""
        return np.concatenate([np.asarray(w, float) for w in (
            self.orientation_weight, self.position_weight, self.angular_velocity_weight,
            self.velocity_weight)])


@dataclass(slots=True)
class MPCPlan:
    """One solve's result.

    Attributes:
        forces: planned forces (N, nf, 3) [N], world frame (zero for swing steps).
        stance: the schedule the plan was made for (N, nf) bool.
        states: predicted states x_1..x_N (N, 12) under those forces.
        success: the QP was solved and its solution is finite.
        status: the backend's status name.
        iterations: the backend's iteration count.
        solve_time_s: wall time of assembly + solve [s].
    """

    forces: np.ndarray
    stance: np.ndarray
    states: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time_s: float


def _in_heading_frame(gamma: np.ndarray, free: np.ndarray, reference: np.ndarray,
                      heading: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The prediction and the reference with the CoM's position and velocity rows in the
    frame turned by ``heading`` about the vertical (Rz(heading)^T applied to those rows)."""
    n_steps = reference.shape[0]
    rot_t = np.array([[math.cos(heading), math.sin(heading), 0.0],
                      [-math.sin(heading), math.cos(heading), 0.0], [0.0, 0.0, 1.0]])
    gamma = gamma.reshape(n_steps, 12, -1).copy()
    free = free.reshape(n_steps, 12).copy()
    reference = reference.copy()
    for rows in (slice(3, 6), slice(9, 12)):
        gamma[:, rows] = np.einsum("ab,kbn->kan", rot_t, gamma[:, rows])
        free[:, rows] = free[:, rows] @ rot_t.T
        reference[:, rows] = reference[:, rows] @ rot_t.T
    return gamma.reshape(12 * n_steps, -1), free.reshape(-1), reference


def cross_matrix(r: np.ndarray) -> np.ndarray:
    """[r]_x for r of shape (..., 3): [r]_x f = r x f, shape (..., 3, 3)."""
    out = np.zeros(r.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -r[..., 2], r[..., 1]
    out[..., 1, 0], out[..., 1, 2] = r[..., 2], -r[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -r[..., 1], r[..., 0]
    return out


class ConvexMPC:
    """The single-rigid-body force MPC (see the module docstring).

    Args:
        settings: horizon, step and weights.
        feet: number of feet nf.
        pyramid: a stance foot's friction pyramid, ``pyramid @ f <= 0`` (rows, 3) [-]
            (``PointContact.pyramid``).
        stance_bounds: (lower, upper) of a stance foot's force (3,) [N]
            (``PointContact.stance_bounds``).
    """

    def __init__(self, settings: MPCSettings, feet: int, pyramid: np.ndarray,
                 stance_bounds: tuple[np.ndarray, np.ndarray]) -> None:
        self.settings, self.feet = settings, feet
        n_steps, dt = settings.horizon, settings.step
        self.solver = make_solver(DEFAULT_SOLVER, **MPC_SOLVER_SETTINGS)
        """The QP backend (persistent: each solve warm-starts from the previous one)."""
        self._n = n_steps * 3 * feet
        k = np.arange(n_steps)
        lag = k[:, None] - k[None, :]  # steps from the force's step j to the state's k - 1
        causal = lag >= 0
        self._pos_gain = np.where(causal, (lag + 0.5) * dt * dt, 0.0)  # (N, N)
        self._vel_gain = np.where(causal, dt, 0.0)
        self._q = np.tile(settings.state_weight, n_steps)
        self._pyramid = np.asarray(pyramid, float)
        self._cones: dict[int, np.ndarray] = {}  # stance count -> the stacked pyramids
        self._stance_lb, self._stance_ub = (np.asarray(b, float) for b in stance_bounds)

    def prediction(self, x0: np.ndarray, feet: np.ndarray, mass: float, inertia: np.ndarray,
                   wrench: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(Gamma (12 N, 3 nf N), x_free (12 N,)): X = Gamma U + x_free for x0 (12,), feet
        positions relative to the CoM (N, nf, 3) [m], mass [kg], world inertia (3, 3)
        [kg m^2] and a constant extra wrench (F_d, M_d) (6,) [N, N m] on the body."""
        n_steps, nf = self.settings.horizon, self.feet
        dt = self.settings.step
        inv_inertia = np.linalg.inv(inertia)
        yaw = x0[2]
        rz_t = np.array([[math.cos(yaw), math.sin(yaw), 0.0],
                         [-math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        angular = inv_inertia @ cross_matrix(feet)  # (N, nf, 3, 3): I^-1 [r]_x
        # Gamma[k, row, j, i, col]: the gain of step j's force on state k (no sum over j),
        # times the row of the body's response to foot i's force; as broadcast products
        pos_gain = self._pos_gain[:, None, :, None, None]  # (N, 1, N, 1, 1)
        vel_gain = self._vel_gain[:, None, :, None, None]
        gamma = np.zeros((n_steps, 12, n_steps, nf, 3))
        gamma[:, 0:3] = pos_gain * (rz_t @ angular).transpose(2, 0, 1, 3)  # (a, j, i, c)
        gamma[:, 6:9] = vel_gain * angular.transpose(2, 0, 1, 3)
        per_mass = (np.eye(3) / mass)[:, None, None, :]  # (a, 1, 1, c): any foot alike
        gamma[:, 3:6] = pos_gain * per_mass
        gamma[:, 9:12] = vel_gain * per_mass
        extra = np.zeros(6) if wrench is None else np.asarray(wrench, float)
        lin_acc = GRAVITY + extra[:3] / mass
        ang_acc = inv_inertia @ extra[3:]
        steps = (np.arange(n_steps) + 1.0) * dt  # time of x_k
        theta0, p0, omega0, v0 = x0[0:3], x0[3:6], x0[6:9], x0[9:12]
        free = np.empty((n_steps, 12))
        free[:, 0:3] = theta0 + np.outer(steps, rz_t @ omega0) \
            + np.outer(0.5 * steps**2, rz_t @ ang_acc)
        free[:, 3:6] = p0 + np.outer(steps, v0) + np.outer(0.5 * steps**2, lin_acc)
        free[:, 6:9] = omega0 + np.outer(steps, ang_acc)
        free[:, 9:12] = v0 + np.outer(steps, lin_acc)
        return gamma.reshape(12 * n_steps, self._n), free.reshape(-1)

    def plan(self, x0: np.ndarray, reference: np.ndarray, feet: np.ndarray,
             stance: np.ndarray, mass: float, inertia: np.ndarray,
             wrench: np.ndarray | None = None, heading: float = 0.0,
             frames: np.ndarray | None = None, caps: np.ndarray | None = None) -> MPCPlan:
        """Solve for the forces over the horizon.

        Args:
            x0: current state (12,).
            reference: x_ref,1..N (N, 12).
            feet: foot positions relative to the CoM at each step (N, nf, 3) [m], world.
            stance: whether each foot stands during each step (N, nf) bool.
            mass, inertia, wrench: see :meth:`prediction`.
            heading: the reference's yaw [rad]: the position and velocity weights apply
                along its heading (x forward, y to the left), not the world's axes.
            frames: the ground's contact frame under each foot at each step (N, nf, 3, 3),
                or None (flat ground: world axes).
            caps: each foot's normal-force cap at each step (N, nf) [N] (force ramps at
                contact switches; a cap below the lower bound lowers it), or None.
        """
        start = time.perf_counter()
        gamma, free = self.prediction(x0, feet, mass, inertia, wrench)
        world = gamma, free
        if frames is not None:  # the forces' columns in each foot's ground axes
            n_steps = self.settings.horizon
            gamma = np.einsum("rkia,kiac->rkic", gamma.reshape(-1, n_steps, self.feet, 3),
                              frames).reshape(gamma.shape)
        reference = np.asarray(reference, float)
        if heading != 0.0:
            gamma, free, reference = _in_heading_frame(gamma, free, reference, heading)
        down = np.asarray(stance, bool).reshape(-1)
        # only the stance feet's forces are variables (a swing foot's are zero): half the
        # size for a trot, and a solve about 4x cheaper than bounding them to zero
        cols = np.flatnonzero(np.repeat(down, 3))
        active = gamma[:, cols]
        weighted = self._q[:, None] * active
        hessian = 2.0 * active.T @ weighted
        hessian[np.diag_indices_from(hessian)] += 2.0 * self.settings.force_weight
        nominal = self._nominal(stance, mass, wrench, caps)
        if frames is not None:
            nominal = np.einsum("kiac,kia->kic", frames,
                                nominal.reshape(-1, self.feet, 3)).reshape(-1)
        nominal = nominal[cols]
        gradient = (2.0 * weighted.T @ (free - reference.reshape(-1))
                    - 2.0 * self.settings.force_weight * nominal)
        scale = 1.0 / float(np.max(np.diag(hessian)))  # the same minimizer, better scaled
        hessian *= scale
        gradient *= scale
        feet_down = int(down.sum())
        lb, ub = np.tile(self._stance_lb, feet_down), np.tile(self._stance_ub, feet_down)
        if caps is not None:
            ub[2::3] = np.minimum(ub[2::3], np.asarray(caps, float).reshape(-1)[down])
            lb[2::3] = np.minimum(lb[2::3], ub[2::3])
        result = self.solver.solve(self._qp(hessian, gradient, lb, ub, feet_down))
        u = np.zeros(self._n)
        if result.success:  # exactly inside the bounds, as a solver's tolerance may leave
            u[cols] = np.minimum(np.maximum(result.x, lb), ub)  # it just outside; swing: 0
        else:
            u.fill(np.nan)
        n_steps = self.settings.horizon
        forces = u.reshape(n_steps, self.feet, 3)
        if frames is not None:  # back to world axes
            forces = np.einsum("kiac,kic->kia", frames, forces)
            u = forces.reshape(-1)
        return MPCPlan(forces=forces, stance=down.reshape(n_steps, -1),
                       states=(world[0] @ u + world[1]).reshape(n_steps, 12),
                       success=result.success, status=result.status,
                       iterations=result.iterations,
                       solve_time_s=time.perf_counter() - start)

    def _nominal(self, stance: np.ndarray, mass: float, wrench: np.ndarray | None,
                 caps: np.ndarray | None = None) -> np.ndarray:
        """The forces the regularization pulls towards (3 nf N,): the body's weight (and
        the extra wrench's vertical force) shared equally by the stance feet of each step;
        with force caps, in proportion to them (a foot ramping in or out takes its share
        of the weight as its cap allows it)."""
        stance = np.asarray(stance, bool)
        lift = mass * -GRAVITY[2] - (0.0 if wrench is None else float(wrench[2]))
        nominal = np.zeros(stance.shape + (3,))
        if caps is None:
            counts = np.maximum(stance.sum(axis=1, keepdims=True), 1)
            nominal[..., 2] = stance * lift / counts
        else:
            share = stance * np.asarray(caps, float)
            total = share.sum(axis=1, keepdims=True)
            nominal[..., 2] = np.divide(share * lift, total, out=np.zeros_like(share),
                                        where=total > 0.0)
        return nominal.reshape(-1)

    def _qp(self, hessian: np.ndarray, gradient: np.ndarray, lb: np.ndarray,
            ub: np.ndarray, feet_down: int) -> DenseQP:
        """The QP on the forces of ``feet_down`` (step, foot) stances: the cost, each
        stance force's friction pyramid (``cone @ f <= 0``) and its bounds."""
        cone = self._cones.get(feet_down)
        if cone is None:
            cone = self._cones[feet_down] = np.kron(np.eye(feet_down), self._pyramid)
        n = 3 * feet_down
        return DenseQP(H=hessian, g=gradient, A=np.zeros((0, n)), b=np.zeros(0), C=cone,
                       l=np.full(cone.shape[0], -np.inf), u=np.zeros(cone.shape[0]),
                       lb=lb, ub=ub)

"""A Pinocchio model plus the conventions the controllers, allocators and plants share.

* The **task** is the world-frame position of one frame (the tool point, ``ee_frame``)
  along chosen world axes (``task_axes``: 0 = x, 1 = y, 2 = z). The task state is
  interleaved per axis, as in the paper: ``X = [p_1, pdot_1, p_2, pdot_2, ...]`` (m, m/s).
* **Actuation**: every joint is actuated except a free-flyer root (the trunk of a legged
  robot). ``actuated`` lists the actuated entries of v; the efforts ``tau`` (na,) enter the
  dynamics as ``S^T tau`` with the selection matrix S (na, nv).
* **Contacts**: ``contact_frames`` names the frames that touch the ground (the feet of a
  legged robot; empty for fixed and rail-mounted robots).
* **Pushes** act on ``base_joint``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from robots.compiled_pass import CompiledPass, unsupported_joints
from robots.errors import ConfigError, close_matches
from robots.extension import has_dynamics_pass
from robots.kinematics import Kinematics, TaskKinematics, interleave

AXIS_NAMES = ("x", "y", "z")

__all__ = ["AXIS_NAMES", "Kinematics", "Robot", "TaskKinematics", "interleave"]


@dataclass
class Robot:
    """A Pinocchio model, its task frame and axes, its actuation and contacts.

    Each instance owns its ``pin.Data``; a plant and a controller built from the same
    description must each have their own ``Robot`` (they may also differ in masses).

    Attributes:
        model: the Pinocchio model.
        ee_frame: name of the task (tool) frame.
        task_axes: world axes tracked (0 = x, 1 = y, 2 = z).
        base_joint: name of the joint that external pushes act on.
        contact_frames: frames in contact with the ground (point contacts).
        sole_frames: the centres of flat soles, each standing on four consecutive
            ``contact_frames`` (its corners, :mod:`robots.soles`), or () for point feet.
        name: a label for messages and logs.
        effort_limit_override: |effort| limits per actuated joint [N or N m] replacing
            the model's ``effortLimit`` (None keeps the model's).
    """

    model: pin.Model
    ee_frame: str
    task_axes: tuple[int, ...]
    base_joint: str
    contact_frames: tuple[str, ...] = ()
    name: str = ""
    effort_limit_override: np.ndarray | None = None
    data: pin.Data = field(init=False, repr=False)
    ee_frame_id: int = field(init=False)
    sole_frames: tuple[str, ...] = field(default=(), kw_only=True)
    compiled_kinematics: bool = field(default=True, kw_only=True)
    """Run each :class:`Kinematics` pass through the compiled pass where it can
    (:meth:`compiled_pass`); False keeps Pinocchio's Python calls (the same numbers)."""
    base_joint_id: int = field(init=False)

    def __post_init__(self) -> None:
        self.name = self.name or self.model.name
        self._frame_ids: dict[str, int] = {}
        self.data = self.model.createData()
        self.dynamics_data = self.model.createData()
        self.kinematics_pass = 0
        """Counts kinematics passes on ``data`` (a :class:`Kinematics` of an older pass is
        stale and refuses lookups)."""
        self.ee_frame_id = self._named_frame("tool_frame", self.ee_frame)
        if not self.model.existJointName(self.base_joint):
            raise ConfigError("robot.base_joint", self.base_joint, "is not a joint of "
                              f"{self.name!r}" + close_matches(self.base_joint,
                                                              list(self.model.names)))
        self.base_joint_id = self.model.getJointId(self.base_joint)
        self.contact_frame_ids = tuple(self._named_frame(f"contact_frames[{i}]", f)
                                       for i, f in enumerate(self.contact_frames))
        self.axes_index = list(self.task_axes)
        self.axes_rows = index_rows(self.axes_index)
        """``axes_index`` as a basic slice when the axes are evenly spaced (x, z -> 0:3:2),
        which numpy selects without a copy; else the list."""
        self.zero_v = np.zeros(self.model.nv)
        first = self.model.joints[1] if self.model.njoints > 1 else None
        self.floating_base = bool(first is not None and first.shortname() == "JointModelFreeFlyer")
        start = 6 if self.floating_base else 0
        self.actuated = np.arange(start, self.model.nv)
        self.selection = np.eye(self.model.nv)[self.actuated]
        self.tool_on_trunk = bool(self.floating_base and self.model.frames[
            self.ee_frame_id].parentJoint == 1)
        """The tool frame is on the free-flyer trunk itself (a robot without an arm): the
        tool task is then a point of the trunk, carried by the legs."""
        self.manipulator = self._manipulator_columns()
        """Entries of v of the joints that carry the tool (a free-flyer root excluded):
        rail + arm, or the arm on a legged trunk; the free flyer's 6 when
        :attr:`tool_on_trunk` (the paper's mapping then moves the whole robot, its legs
        held, as one rigid body under F)."""
        self.manipulator_rows = index_rows(self.manipulator.tolist())
        """``manipulator`` as a slice where it can be (:func:`index_rows`)."""
        if self.effort_limit_override is not None:
            limit = np.asarray(self.effort_limit_override, float)
            if limit.shape != (self.na,):
                raise ConfigError("plant.effort_limit", limit.tolist(),
                                  f"needs {self.na} entries (one per actuated joint of "
                                  f"{self.name!r})")
            self.effort_limit_override = limit

    # --- sizes and names -------------------------------------------------------------

    @property
    def task_dim(self) -> int:
        """Number of tracked task axes k."""
        return len(self.task_axes)

    @property
    def na(self) -> int:
        """Number of actuated joints (efforts)."""
        return len(self.actuated)

    @property
    def axis_names(self) -> tuple[str, ...]:
        """Names of the task axes, e.g. ``("x", "z")``."""
        return tuple(AXIS_NAMES[a] for a in self.task_axes)

    @property
    def actuated_joint_names(self) -> tuple[str, ...]:
        """Joint names in the order of the efforts tau (one per actuated DOF)."""
        names = []
        for jid in range(1, self.model.njoints):
            joint = self.model.joints[jid]
            if self.floating_base and jid == 1:
                continue
            names += [self.model.names[jid]] * joint.nv
        return tuple(names)

    def frame_id(self, frame: str | int) -> int:
        """Index of frame ``frame`` (a name or an index); unknown names list close ones.

        A name shared by several frames (URDF links and their fixed joints) resolves to
        the BODY frame.
        """
        cached = self._frame_ids.get(frame)  # names only: the per-tick path, looked up first
        if cached is not None:
            return cached
        if isinstance(frame, int | np.integer):
            return int(frame)
        self._frame_ids[frame] = found = self._find_frame(frame)
        return found

    def _named_frame(self, key: str, frame: str) -> int:
        """:meth:`frame_id` of a frame the robot's description names under ``key`` (an
        unknown name is reported under that key, e.g. ``contact_frames[0]``)."""
        try:
            return self.frame_id(frame)
        except ConfigError as exc:
            raise ConfigError(key, exc.value, exc.reason) from None

    def _find_frame(self, frame: str) -> int:
        return find_frame(self.model, frame, self.name)

    def _manipulator_columns(self) -> np.ndarray:
        model = self.model
        if self.tool_on_trunk:
            return np.arange(6)
        columns: list[int] = []
        for jid in model.supports[model.frames[self.ee_frame_id].parentJoint][1:]:
            if self.floating_base and jid == 1:
                continue
            columns += range(model.idx_vs[jid], model.idx_vs[jid] + model.nvs[jid])
        return np.asarray(columns, dtype=int)

    # --- limits ----------------------------------------------------------------------

    @property
    def effort_limit(self) -> np.ndarray:
        """|effort| limit per actuated joint [N or N m] (na,); inf where unlimited."""
        if self.effort_limit_override is not None:
            return self.effort_limit_override.copy()
        limit = np.asarray(self.model.effortLimit, dtype=float)[self.actuated]
        return np.where(limit > 0.0, limit, np.inf)

    # --- kinematics and dynamics -----------------------------------------------------

    def compiled_pass(self) -> CompiledPass | None:
        """The model's compiled pass (the task frame, then the contact frames), built at the
        first call from the model as it is then (a model changed afterwards needs
        :meth:`forget_compiled_pass`); None where the extension lacks it, a joint cannot be
        rebuilt (:func:`~robots.compiled_pass.unsupported_joints`) or
        :attr:`compiled_kinematics` is off."""
        if not self.compiled_kinematics:
            return None
        built = self.__dict__.get("_compiled_pass", False)
        if built is False:
            built = None
            if has_dynamics_pass() and not unsupported_joints(self.model):
                frames = [self.ee_frame_id] + [f for f in self.contact_frame_ids
                                               if f != self.ee_frame_id]
                built = CompiledPass(self.model, frames)
            self.__dict__["_compiled_pass"] = built
        return built

    def forget_compiled_pass(self) -> None:
        """Rebuild the compiled pass at the next :meth:`kinematics` (after a change of the
        model's inertias, placements or gravity)."""
        self.__dict__.pop("_compiled_pass", None)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state.pop("_compiled_pass", None)  # (an extension object: rebuilt where unpickled)
        return state

    def kinematics(self, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> Kinematics:
        """One kinematics pass at (q, v) measured at time t [s] (see
        :class:`robots.kinematics.Kinematics`)."""
        return Kinematics(self, q, v, t)

    def task_kinematics(self, q: np.ndarray, v: np.ndarray) -> TaskKinematics:
        """The task point's kinematics at (q, v) (one pass; shorthand for ``.task``)."""
        return Kinematics(self, q, v).task

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) (symmetric, nv x nv)."""
        # CRBA fills the upper half; Pinocchio's Python binding copies it into the lower
        # half before returning (tests/test_kinematics.py checks M == M^T exactly)
        return pin.crba(self.model, self.dynamics_data, q).copy()

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(q, v) = C(q, v) v + g(q) so that M a + h = S^T tau (+ contact forces)."""
        return pin.nonLinearEffects(self.model, self.dynamics_data, q, v).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Generalized gravity g(q) (nv,)."""
        return pin.computeGeneralizedGravity(self.model, self.dynamics_data, q).copy()

    def total_mass(self) -> float:
        """Sum of all body masses [kg]."""
        return float(sum(inertia.mass for inertia in self.model.inertias))


def find_frame(model: pin.Model, frame: str, owner: str = "") -> int:
    """Index of the frame named ``frame``: the BODY frame when several frames share the
    name (a URDF link and the fixed joint that carries it), else the only frame of that
    name. ConfigError (key ``frame``) when none has it, or several and none is a BODY."""
    if model.existFrame(frame, pin.FrameType.BODY):
        return model.getFrameId(frame, pin.FrameType.BODY)
    matches = [i for i, f in enumerate(model.frames) if f.name == frame]
    if len(matches) == 1:
        return matches[0]
    owner = owner or model.name
    if matches:
        kinds = ", ".join(str(model.frames[i].type).rsplit(".", 1)[-1] for i in matches)
        raise ConfigError("frame", frame, f"names {len(matches)} frames of {owner!r} "
                          f"({kinds}) and none is a link's body frame: name one that is "
                          "unique")
    names = sorted({f.name for f in model.frames})
    raise ConfigError("frame", frame, f"is not a frame of {owner!r}"
                      + close_matches(frame, names))


def frame_index(model: pin.Model, name: str, what: str = "frame") -> int:
    """:func:`find_frame` for callers that take a frame name as an argument rather than
    from a scenario: ValueError naming ``what`` (``"contact frame"``, ``"frame"``) when
    the model has no such frame or the name is ambiguous."""
    if not any(frame.name == name for frame in model.frames):
        raise ValueError(f"{what} {name!r} is not in the model {model.name!r}")
    try:
        return find_frame(model, name)
    except ConfigError as exc:
        raise ValueError(f"{what} {name!r} {exc.reason}") from None


def index_rows(index: list[int]) -> slice | list[int]:
    """``index`` as a slice when its entries are evenly spaced and increasing (indexing
    with a slice is a view and several times cheaper than with a list), else the list."""
    if not index:
        return slice(0, 0)
    if len(index) == 1:
        return slice(index[0], index[0] + 1)
    step = index[1] - index[0]
    if step > 0 and all(b - a == step for a, b in zip(index, index[1:], strict=False)):
        return slice(index[0], index[-1] + 1, step)
    return index

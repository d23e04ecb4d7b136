"""The independent check of :class:`robots.contact_plant.ContactPlant` on MuJoCo 4.0.

The same URDF is loaded by MuJoCo's own parser (after three edits made on a copy in a
temporary directory, never next to the package data: a ``<mujoco><compiler meshdir=...
strippath="true" discardvisual="true" fusestatic="false"/></mujoco>`` element, the
dummy ``base`` link's off-diagonal inertia set to zero, collision meshes removed since
only the feet touch anything). Then, with ``mujoco.MjSpec``: a free joint on ``base``,
the locked joints (the gripper) removed and their child bodies fixed at the locked angle,
every geom made non-colliding except the foot spheres, a ground plane, elliptic cones.
A shaped ground (:class:`robots.terrain.Ground`, not flat) becomes a height field
sampled on the terrain's ``extent`` at its ``resolution`` instead of the plane: MuJoCo
collides the spheres with its triangles, the Pinocchio plant with the smooth function.

Contact point: as in :mod:`robots.contact_plant`, the lowest point of a sphere of radius
``foot_radius`` centred on the foot frame origin. A radius of 0 is modelled by a 0.1 mm
sphere on a plane lowered by 0.1 mm, so the foot frame origin touches z = 0.

State conventions (verified in tests/test_mujoco_plant.py):

* MuJoCo free joint: qpos = [p (world), quaternion w x y z], qvel = [linear velocity of
  the body origin in the WORLD frame, angular velocity in the BODY frame].
* Pinocchio free flyer: q = [p, quaternion x y z w], v = [R^T p_dot, omega_body], both
  in the LOCAL frame. So v_lin = R^T qvel_lin, v_ang = qvel_ang, and joints are mapped by
  name (MuJoCo orders the legs FR, FL, RR, RL; Pinocchio FL, FR, RL, RR).

Known differences from the Pinocchio plant. MuJoCo contacts are soft (solref 5 ms here):
the feet sink about 0.4 mm under the B1's weight and creep by tens of micrometres under
tangential load (``noslip_iterations`` removes most of it). MuJoCo solves a convex
relaxation of Coulomb friction (no De Saxce correction), so a sliding sphere is pushed
off the ground by about mu |v_t| h per step: sliding feet chatter (momentary lift-offs,
``lift_off_count`` grows) where the Pinocchio plant (NCP) keeps them on the ground.
Averaged over time, the friction force is still mu times the normal force.
"""

from __future__ import annotations

import re
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from robots.contact_base import ContactPlantBase, PushForce
from robots.contact_plant import FOOT_RADIUS
from robots.plant import PlantState
from robots.soles import offset_in_parent
from robots.terrain import Ground, frame_of_normal, height_grid, shaped

_MIN_RADIUS = 1e-4


def _edited_urdf(urdf: Path, root_link: str = "base") -> str:
    """URDF text MuJoCo can compile: compiler element, PD base inertia (of ``root_link``),
    no meshes."""
    text = urdf.read_text()
    meshdir = urdf.parent.parent / "meshes"
    compiler = (f'<mujoco><compiler meshdir="{meshdir}" strippath="true" '
                'discardvisual="true" fusestatic="false"/></mujoco>')
    text = re.sub(r"(<robot[^>]*>)", lambda mt: mt.group(1) + compiler, text, count=1)

    def zero_off_diagonal(mt: re.Match[str]) -> str:
        return re.sub(r'(i(?:xy|xz|yz))="[^"]*"', r'\1="0"', mt.group(0))

    text = re.sub(rf'<link name="{re.escape(root_link)}">.*?</link>', zero_off_diagonal, text,
                  count=1, flags=re.S)
    return re.sub(r"<collision>(?:(?!</collision>).)*<mesh[^>]*/>(?:(?!</collision>).)*"
                  r"</collision>", "", text, flags=re.S)


def build_mujoco_model(urdf: Path, contact_frames: Sequence[str], mu: float,
                       foot_radius: float, timestep: float,
                       locked_joints: Mapping[str, float],
                       noslip_iterations: int = 10,
                       solref: tuple[float, float] = (0.005, 1.0),
                       point_masses: Mapping[str, tuple[Sequence[float], float]] | None = None,
                       ground: Ground | None = None,
                       ground_map: tuple[Sequence[float], float] | None = None,
                       contact_points: Mapping[str, tuple[str, Sequence[float]]] | None = None,
                       root_link: str = "base") -> mujoco.MjModel:
    """Compile the URDF into a MuJoCo model standing on a plane (see module docstring),
    or on ``ground`` sampled over ``ground_map`` = (extent [x_min, x_max, y_min, y_max]
    [m], grid spacing [m]) when ``ground`` is given and not flat.

    ``point_masses`` adds, per link name, a point mass [kg] at a position in that link's
    frame [m] (the object a robot carries at its tool; 1e-8 kg m^2 of rotational inertia,
    which MuJoCo requires of a massive body).

    ``solref`` = (time constant [s], damping ratio) of the foot-ground contacts; 5 ms
    (MuJoCo's default is 20 ms) keeps the load-bearing sinkage near 0.3 mm.

    ``contact_points`` names, per contact frame that is no link of the URDF (a sole's
    corner, :mod:`robots.soles`), the link it is fixed to and its position in that link's
    frame [m]: a massless body welded there carries its sphere. ``root_link``: the URDF's
    root link, which gets the free joint.
    """
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / urdf.name
        path.write_text(_edited_urdf(Path(urdf), root_link))
        spec = mujoco.MjSpec.from_file(str(path))
    root = spec.body(root_link)
    if root is None:
        raise ValueError(f"{urdf} has no link named {root_link!r}")
    root.add_freejoint()
    for name, angle in locked_joints.items():
        joint = spec.joint(name)
        if joint is None:
            raise ValueError(f"locked joint {name!r} is not in {urdf}")
        body = joint.parent
        rot = np.zeros(4)
        mujoco.mju_axisAngle2Quat(rot, np.asarray(joint.axis, float), float(angle))
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, np.asarray(body.quat, float), rot)
        body.quat = quat
        spec.delete(joint)
    for link, (position, mass) in (point_masses or {}).items():
        parent = spec.body(link)
        if parent is None:
            raise ValueError(f"point-mass link {link!r} is not a link of {urdf}")
        if mass > 0.0:
            parent.add_body(name=f"{link}_point_mass", pos=list(position), mass=float(mass),
                            inertia=[1e-8, 1e-8, 1e-8])
    radius = max(foot_radius, _MIN_RADIUS)
    feet = set(contact_frames)
    for geom in spec.geoms:
        geom.contype = geom.conaffinity = 0
    for name, (link, position) in (contact_points or {}).items():
        parent = spec.body(link)
        if parent is None:
            raise ValueError(f"contact point {name!r}: {link!r} is not a link of {urdf}")
        parent.add_body(name=name, pos=[float(x) for x in position])
    for name in feet:
        body = spec.body(name)
        if body is None:
            raise ValueError(f"contact frame {name!r} is not a link of {urdf}")
        body.add_geom(name=f"{name}_contact", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                      size=[radius, 0, 0], contype=1, conaffinity=0, condim=3,
                      friction=[mu, 0, 0], group=3, solref=list(solref))
    surface = dict(name="ground", contype=0, conaffinity=1, condim=3, friction=[mu, 0, 0],
                   solref=list(solref))
    if shaped(ground) is None:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1],
                                pos=[0, 0, foot_radius - radius], **surface)
    else:
        _add_height_field(spec, ground, *(ground_map or ([-2.0, 8.0, -3.0, 3.0], 0.02)),
                          foot_radius - radius, surface)
    spec.option.timestep = timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.noslip_iterations = noslip_iterations
    return spec.compile()


def _add_height_field(spec: mujoco.MjSpec, ground: Ground, extent: Sequence[float],
                      resolution: float, lowered: float, surface: dict) -> None:
    """The ground as an ``mjGEOM_HFIELD`` over ``extent``, its surface ``lowered`` [m]
    (<= 0: the small sphere of a point foot) below the ground's (rows along y)."""
    x, y, h = height_grid(ground, list(extent), resolution)
    low, high = float(h.min()), float(h.max())
    rise = max(high - low, 1e-6)
    spec.add_hfield(name="ground", size=[0.5 * (x[-1] - x[0]), 0.5 * (y[-1] - y[0]), rise,
                                         0.1],
                    nrow=len(y), ncol=len(x), userdata=((h - low) / rise).ravel().tolist())
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="ground",
                            pos=[0.5 * (x[0] + x[-1]), 0.5 * (y[0] + y[-1]), low + lowered],
                            **surface)


class MujocoContactPlant(ContactPlantBase):
    """MuJoCo plant with the interface of :class:`robots.contact_plant.ContactPlant`.

    Args: as :class:`~robots.contact_plant.ContactPlant`, plus
        urdf: the URDF the Pinocchio model was built from.
        locked_joints: joints of the URDF absent from ``model``, name -> angle [rad].
        noslip_iterations: MuJoCo's post-solve no-slip iterations (0 = pure soft model).
        point_masses: link name -> (position in the link frame [m], mass [kg]) to add.
        ground, ground_map: the ground's shape (None: the plane z = 0) and, for a shaped
            one, the height field's (extent [m], spacing [m]) (:func:`build_mujoco_model`).
    Default timestep 0.5 ms.
    """

    def __init__(self, model: pin.Model, contact_frames: Sequence[str], q0: np.ndarray,
                 v0: np.ndarray | None = None, mu: float = 0.7,
                 effort_limit: np.ndarray | None = None, actuated: np.ndarray | None = None,
                 push: PushForce | None = None, timestep: float = 5e-4,
                 foot_radius: float = FOOT_RADIUS, *, urdf: Path,
                 locked_joints: Mapping[str, float] | None = None,
                 noslip_iterations: int = 10,
                 point_masses: Mapping[str, tuple[Sequence[float], float]] | None = None,
                 ground: Ground | None = None,
                 ground_map: tuple[Sequence[float], float] | None = None) -> None:
        super().__init__(model, contact_frames, q0, v0, mu, effort_limit, actuated, push,
                         timestep, foot_radius, ground)
        root = root_link(model)
        self.mj_model = build_mujoco_model(Path(urdf), self.contact_frames, self.mu,
                                           self.foot_radius, self.timestep,
                                           locked_joints or {}, noslip_iterations,
                                           point_masses=point_masses, ground=self.ground,
                                           ground_map=ground_map,
                                           contact_points=_contact_points(model,
                                                                          self.contact_frames),
                                           root_link=root)
        self.mj_data = mujoco.MjData(self.mj_model)
        mj = self.mj_model
        if mj.nv != model.nv:
            raise ValueError(f"MuJoCo has nv={mj.nv}, Pinocchio nv={model.nv}: lock the "
                             "same joints in both")
        pin_q, pin_v, mj_q, mj_v = [], [], [], []
        for jid in range(2, model.njoints):
            jnt = mj.joint(model.names[jid])
            pin_q.append(model.joints[jid].idx_q)
            pin_v.append(model.joints[jid].idx_v)
            mj_q.append(mj.jnt_qposadr[jnt.id])
            mj_v.append(mj.jnt_dofadr[jnt.id])
        self._pin_q, self._pin_v = np.array(pin_q, int), np.array(pin_v, int)
        self._mj_q, self._mj_v = np.array(mj_q, int), np.array(mj_v, int)
        self._root = mj.body(root).id
        self._feet = [mj.body(f).id for f in self.contact_frames]
        self._foot_geoms = {mj.geom(f"{f}_contact").id: i
                            for i, f in enumerate(self.contact_frames)}
        self._ground = mj.geom("ground").id
        self._mj_tau_idx = self._mj_v[np.searchsorted(self._pin_v, self.actuated)]
        self._jacp = np.zeros((3, mj.nv))
        self.to_mujoco(self.state.q, self.state.v)

    def to_mujoco(self, q: np.ndarray, v: np.ndarray) -> None:
        """Write a Pinocchio state (q, v) into mj_data (qpos, qvel), then mj_forward.

        Low level: ``self.state`` is not changed (the constructor uses this for q0, v0).
        """
        d = self.mj_data
        d.qpos[:3] = q[:3]
        quat = np.array([q[6], q[3], q[4], q[5]])
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, d.qpos[3:7])
        d.qvel[:3] = rot.reshape(3, 3) @ v[:3]
        d.qvel[3:6] = v[3:6]
        d.qpos[self._mj_q] = q[self._pin_q]
        d.qvel[self._mj_v] = v[self._pin_v]
        mujoco.mj_forward(self.mj_model, d)

    def from_mujoco(self) -> tuple[np.ndarray, np.ndarray]:
        """The Pinocchio state (q, v) of mj_data."""
        d = self.mj_data
        q = np.zeros(self.model.nq)
        v = np.zeros(self.model.nv)
        q[:3] = d.qpos[:3]
        quat = d.qpos[3:7] / np.linalg.norm(d.qpos[3:7])
        q[3:6], q[6] = quat[1:], quat[0]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat)
        v[:3] = rot.reshape(3, 3).T @ d.qvel[:3]
        v[3:6] = d.qvel[3:6]
        q[self._pin_q] = d.qpos[self._mj_q]
        v[self._pin_v] = d.qvel[self._mj_v]
        return q, v

    def foot_positions(self) -> np.ndarray:
        """World positions (n, 3) [m] of the foot frame origins (sphere centres)."""
        return np.array([self.mj_data.xpos[b] for b in self._feet])

    def step(self, tau: np.ndarray, dt: float) -> PlantState:
        """Advance by dt [s] with actuated efforts tau (na,) [N m], clipped to the limits."""
        n = self._substeps(dt)
        mj, d = self.mj_model, self.mj_data
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self._mj_tau_idx] = self._clip(tau)
        t = self.state.t
        for _ in range(n):
            if self.push is not None:
                f = np.asarray(self.push(t), float)
                arm = d.xpos[self._root] - d.xipos[self._root]
                d.xfrc_applied[self._root, :3] = f
                d.xfrc_applied[self._root, 3:] = np.cross(arm, f)
            mujoco.mj_step(mj, d)
            t += self.timestep
            self._record()
        q, v = self.from_mujoco()
        self.state = PlantState(q, v, t)
        return self.state

    def _record(self) -> None:
        mj, d = self.mj_model, self.mj_data
        n = len(self._feet)
        force = np.zeros((n, 3))
        wrench = np.zeros(6)
        for k in range(d.ncon):
            con = d.contact[k]
            geoms = (int(con.geom[0]), int(con.geom[1]))
            foot = self._foot_geoms.get(geoms[1], self._foot_geoms.get(geoms[0]))
            if foot is None or self._ground not in geoms:
                continue
            mujoco.mj_contactForce(mj, d, k, wrench)
            f_world = con.frame.reshape(3, 3).T @ wrench[:3]  # force on geom2 from geom1
            force[foot] += f_world if geoms[1] != self._ground else -f_world
        centres = self.foot_positions()
        if self.ground is None:
            frames, points = None, centres - [0.0, 0.0, self.foot_radius]
        else:
            frames = frame_of_normal(self.ground.closest_point(centres)[1])
            points = centres - self.foot_radius * frames[:, :, 2]
        v_t = np.zeros((n, 2))
        for i, body in enumerate(self._feet):
            mujoco.mj_jac(mj, d, self._jacp, None, points[i], body)
            v = self._jacp @ d.qvel
            v_t[i] = v[:2] if frames is None else frames[i].T[:2] @ v
        self._log.update(force, points, v_t, self.timestep, frames)


def _contact_points(model: pin.Model, frames: Sequence[str]) -> dict[str, tuple[str, np.ndarray]]:
    """The contact frames that are operational frames (sole corners), each with the link it
    hangs from and its position there (:func:`robots.soles.offset_in_parent`)."""
    return {f: offset_in_parent(model, f) for f in frames
            if model.frames[model.getFrameId(f)].type == pin.FrameType.OP_FRAME}


def root_link(model: pin.Model) -> str:
    """The link the free flyer carries (the URDF's root link): the first body frame on
    joint 1."""
    return next(f.name for f in model.frames
                if f.type == pin.FrameType.BODY and f.parentJoint == 1)

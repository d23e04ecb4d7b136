"""The paper's robot: a base on a prismatic x rail carrying a 1-DOF arm.

Frames and conventions (docs/architecture.md, "Conventions"): world x horizontal, z up;
the paper's vertical "y_e" is our z. The arm angle theta is measured from +x towards +z,
so the revolute axis is -y. The end effector (the object, a point mass) sits at the arm
tip:

    x_e = x_b + l cos(theta),    z_e = l sin(theta).

Everything kinematic and dynamic is computed by Pinocchio from the model built here;
the closed-form expressions at the bottom exist only so that tests can compare
Pinocchio against the textbook formulas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.robot import Robot

BASE_JOINT = "base_x"
ARM_JOINT = "arm"
EE_FRAME = "ee"


@dataclass(frozen=True)
class PlanarArmParams:
    """Physical parameters of the base + arm + object system.

    Attributes:
        base_mass: m_b, mass of the moving base [kg].
        arm_mass: m_a, mass of the uniform rod [kg].
        arm_length: l, rod length from pivot to object [m].
        arm_com_ratio: l_a, rod COM at l_a * l from the pivot [-].
        object_mass: m_o, point mass at the arm tip [kg].
        gravity: g, magnitude of gravity along -z [m/s^2].
    """

    base_mass: float = 0.85
    arm_mass: float = 0.4
    arm_length: float = 0.3
    arm_com_ratio: float = 0.5
    object_mass: float = 5.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for name in ("base_mass", "arm_mass", "arm_length", "object_mass", "gravity"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be positive, got {value!r}")
        if not 0.0 < self.arm_com_ratio <= 1.0:
            raise ValueError(f"arm_com_ratio must lie in (0, 1], got {self.arm_com_ratio!r}")

    @property
    def arm_inertia_com(self) -> float:
        """Rod inertia about its COM and the joint axis, m_a l^2 / 12 [kg m^2]."""
        return self.arm_mass * self.arm_length**2 / 12.0


def build_planar_arm_model(params: PlanarArmParams) -> pin.Model:
    """Build the Pinocchio model of the base + arm + object from ``params``.

    Joints: ``base_x`` (prismatic along world x, generalized force F_b [N]) and ``arm``
    (revolute about -y, generalized force tau [N m]). Frame ``ee`` is at the arm tip.
    """
    model = pin.Model()
    model.name = "planar_base_arm"
    model.gravity.linear = np.array([0.0, 0.0, -params.gravity])

    base_id = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), BASE_JOINT)
    # The base is a point mass on the rail; its rotational inertia never enters.
    model.appendBodyToJoint(
        base_id, pin.Inertia(params.base_mass, np.zeros(3), np.eye(3) * 1e-3), pin.SE3.Identity()
    )
    base_frame = model.addJointFrame(base_id, 0)
    model.addBodyFrame("base", base_id, pin.SE3.Identity(), base_frame)

    arm_id = model.addJoint(
        base_id, pin.JointModelRevoluteUnaligned(0.0, -1.0, 0.0), pin.SE3.Identity(), ARM_JOINT
    )
    length = params.arm_length
    i_com = params.arm_inertia_com
    rod = pin.Inertia(
        params.arm_mass,
        np.array([params.arm_com_ratio * length, 0.0, 0.0]),
        np.diag([1e-6, i_com, i_com]),
    )
    tip = pin.SE3(np.eye(3), np.array([length, 0.0, 0.0]))
    obj = pin.Inertia(params.object_mass, np.zeros(3), np.zeros((3, 3)))
    model.appendBodyToJoint(arm_id, rod, pin.SE3.Identity())
    model.appendBodyToJoint(arm_id, obj, tip)
    arm_frame = model.addJointFrame(arm_id, base_frame)
    model.addBodyFrame("arm_link", arm_id, pin.SE3.Identity(), arm_frame)
    model.addFrame(pin.Frame(EE_FRAME, arm_id, arm_frame, tip, pin.FrameType.OP_FRAME))

    model.effortLimit = np.full(model.nv, np.inf)
    return model


def planar_arm(params: PlanarArmParams | None = None) -> Robot:
    """The paper's robot as a :class:`Robot` tracking (x_e, z_e) of frame ``ee``."""
    params = params or PlanarArmParams()
    model = build_planar_arm_model(params)
    return Robot(model=model, ee_frame=EE_FRAME, task_axes=(0, 2), base_joint=BASE_JOINT)


def configuration(x_b: float, theta: float) -> np.ndarray:
    """Generalized position q = [x_b, theta] (m, rad) in Pinocchio's ordering."""
    return np.array([x_b, theta])


def inverse_kinematics(
    params: PlanarArmParams, x_e: float, z_e: float, elbow_forward: bool = True
) -> np.ndarray:
    """Joint configuration putting the tip at (x_e, z_e) with the arm pointing forward.

    The system is redundant in x only through the base; for a tip target the arm angle is
    fixed by z_e and the base supplies the rest.
    """
    s = z_e / params.arm_length
    if abs(s) >= 1.0:
        raise ValueError(f"z_e = {z_e!r} m is out of the arm's reach (|z_e| < {params.arm_length})")
    theta = np.arcsin(s) if elbow_forward else np.pi - np.arcsin(s)
    return configuration(x_e - params.arm_length * np.cos(theta), theta)


# --- closed-form references (tests only compare Pinocchio against these) -------------


def analytic_mass_matrix(params: PlanarArmParams, theta: float) -> np.ndarray:
    """M(q) of the corrected paper eq. (1): coupling -(m_a l_a + m_o) l sin(theta)."""
    p = params
    coupling = -(p.arm_mass * p.arm_com_ratio + p.object_mass) * p.arm_length * np.sin(theta)
    m22 = p.arm_inertia_com + (p.arm_mass * p.arm_com_ratio**2 + p.object_mass) * p.arm_length**2
    return np.array(
        [[p.base_mass + p.arm_mass + p.object_mass, coupling], [coupling, m22]]
    )


def analytic_gravity(params: PlanarArmParams, theta: float) -> np.ndarray:
    """Generalized gravity g(q) with M a + C v + g = tau: [0, (m_a l_a + m_o) g l cos(theta)]."""
    p = params
    return np.array(
        [0.0, (p.arm_mass * p.arm_com_ratio + p.object_mass) * p.gravity * p.arm_length
         * np.cos(theta)]
    )

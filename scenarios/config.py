"""Scenario files: what is simulated, with which plant, command, disturbance and gains.

A scenario is a TOML file whose tables mirror the dataclasses below; every key has a
default (the paper's values), so a file states only what it changes. Any key can be
overridden from the command line with ``--set dotted.key=value`` (value parsed as TOML).
Units are SI throughout; angles in scenario files are in degrees (``*_deg``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from robots.planar_arm import PlanarArmParams
from robots.terrain import TerrainSpec
from scenarios.schema import to_dict
from wbc.legged.gait_plan import GaitPlan
from wbc.legged.trunk import TrunkSway
from wbc.legged.trunk_loop import TrunkLoopGains
from wbc.wholebody.terms import WholeBodyGains

_PAPER_ROBOT = PlanarArmParams()
"""The physical defaults live in one place: the robot's own parameter dataclass."""


@dataclass(frozen=True)
class RobotConfig:
    """Which robot: the paper's planar base + arm, or a robot from URDF.

    ``kind = "planar_arm"`` is the paper's robot (its physical constants are the
    ``plant.*_mass`` keys). ``kind = "urdf"`` loads a URDF; ``preset`` names a built-in
    description (``z1-rail``, ``b1z1``; see :mod:`robots.library`) whose fields any key
    given here replaces.

    Attributes:
        kind: ``"planar_arm"`` or ``"urdf"``.
        preset: built-in URDF robot, or absent.
        urdf, srdf: files (relative paths are looked up in example-robot-data first).
        keyframe: SRDF group_state to start from.
        root_joint: ``fixed``, ``prismatic_x`` (a rail along x), ``planar``, ``free_flyer``.
        tool_frame: frame the tool point (and the object) is attached to.
        tool_offset: tool point in that frame [m].
        contact_frames: frames standing on the ground (point contacts).
        locked_joints: joints held rigid at the keyframe.
        start_joints: start positions of joints by name [rad, m], replacing the
            keyframe's.
        start_trunk: a free flyer's start pose [x, y, z, roll, pitch, yaw] [m, rad].
        stance_height: a legged robot's trunk height over the ground [m] with its feet
            kept where they stand (the legs by inverse kinematics), or ``"strongest"``:
            the height where the weakest leg carries most (wbc/legged/load_bound.py).
        task_axes: tracked world axes, e.g. ``["x", "y", "z"]``.
        sole: [length, width] [m] of a flat sole centred on each contact frame (a biped's
            feet), which then stands on its four corners (robots/soles.py).
    """

    kind: str = "planar_arm"
    preset: str | None = None
    urdf: str | None = None
    srdf: str | None = None
    keyframe: str | None = None
    root_joint: str | None = None
    tool_frame: str | None = None
    tool_offset: list[float] | None = None
    contact_frames: list[str] | None = None
    locked_joints: list[str] | None = None
    start_joints: dict[str, float] | None = None
    start_trunk: list[float] | None = None
    stance_height: float | str | None = None
    task_axes: list[str] | None = None
    sole: list[float] | None = None


@dataclass(frozen=True)
class PlantConfig:
    """The simulated (true) robot.

    Attributes:
        base_mass: m_b [kg]. arm_mass: m_a [kg]. arm_length: l [m].
        arm_com_ratio: l_a, rod COM at l_a * l [-]. (These four: planar robot only.)
        object_mass: true mass of the object at the tool point [kg].
        gravity: [m/s^2] along -z.
        integrator: ``"rk4"`` or ``"semi_implicit_euler"`` (robots without contacts).
        substeps: integrator steps per control period (robots without contacts).
        effort_limit: per-actuator |effort| limit [N, N m] enforced by the plant, in the
            order of the actuated joints; absent: the URDF's limits (none for the planar
            robot). It may only lower a URDF limit.
        contact_model: contact simulator of floating-base robots, ``"pinocchio"``
            (default) or ``"mujoco"`` (the independent check).
        friction: Coulomb friction coefficient of the ground [-].
        trunk_load: a payload on a legged robot's trunk that the controllers do not know
            of [kg] (0: none).
    """

    base_mass: float = _PAPER_ROBOT.base_mass
    arm_mass: float = _PAPER_ROBOT.arm_mass
    arm_length: float = _PAPER_ROBOT.arm_length
    arm_com_ratio: float = _PAPER_ROBOT.arm_com_ratio
    object_mass: float = _PAPER_ROBOT.object_mass
    gravity: float = _PAPER_ROBOT.gravity
    integrator: str = "rk4"
    substeps: int = 2
    effort_limit: list[float] | None = None
    contact_model: str = "pinocchio"
    friction: float = 0.7
    trunk_load: float = 0.0


@dataclass(frozen=True)
class InitialConfig:
    """Initial state, at rest. base_x [m]; theta_deg: arm angle from +x towards +z [deg].

    Planar robot only; a URDF robot starts at rest in ``robot.keyframe``."""

    base_x: float = 0.0
    theta_deg: float = 30.0


@dataclass(frozen=True)
class CommandConfig:
    """Piecewise-linear EE command: hold, ramp by ``delta`` over [t_start, t_end], hold.

    Attributes:
        delta: displacement of the command from the start point, one entry per task
            axis ((dx, dz) for the planar robot, (dx, dy, dz) in 3-D) [m], world frame.
        t_start, t_end: ramp start and end [s].
        follow_path: on a walking legged robot, the command rides on the trunk's path
            (``[gait]``): the tool's start offset from the trunk and ``delta`` are carried
            along it and turned with its heading (false: a world-frame command).
    """

    delta: list[float] = field(default_factory=lambda: [0.20, 0.05])
    t_start: float = 1.0
    t_end: float = 3.0
    follow_path: bool = False


@dataclass(frozen=True)
class DisturbanceConfig:
    """Pushes on the base (the rail carriage, or a legged robot's trunk) [N].

    Attributes:
        amplitude, frequency: sinusoid amplitude * sin(2 pi frequency t) [N, Hz].
        step_amplitude, step_time: a constant push of step_amplitude from step_time on [N, s].
        pulse_amplitude, pulse_time, pulse_duration: a push of pulse_amplitude over
            [pulse_time, pulse_time + pulse_duration) [N, s, s] (an impulse-like shove).
        direction: world-frame direction of the push (normalized) [-].
    """

    amplitude: float = 0.0
    frequency: float = 0.0
    step_amplitude: float = 0.0
    step_time: float = 0.0
    pulse_amplitude: float = 0.0
    pulse_time: float = 0.0
    pulse_duration: float = 0.0
    direction: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])


@dataclass(frozen=True)
class FaultsConfig:
    """Sensor and actuator faults (all off by default).

    Attributes:
        sensor_delay_steps: the controller sees the task state this many control steps late.
        actuator_delay_steps: efforts reach the plant this many control steps late.
        dropout_probability: per-step probability that a measurement is lost; the
            controller then holds the last sample it received [-].
        seed: random seed of the dropout process.
    """

    sensor_delay_steps: int = 0
    actuator_delay_steps: int = 0
    dropout_probability: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class NoiseConfig:
    """White Gaussian noise on the measured task state (std per sample) [m, m/s]."""

    position_std: float = 0.0
    velocity_std: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class L1Config:
    """The L1 adaptive law (docs/architecture.md, "The L1 law and its discretization").

    Attributes:
        a_m_block: per-axis 2x2 block of A_m (A_m = blockdiag over axes) [1/s^2, 1/s].
        k: filter gain K = k I [1/s].
        adaptation_period: T_s [s].
        filter: ``"integrator"`` (D = 1/s) or ``"second_order"`` (D = w_f / (s (s + w_f))).
        filter_bandwidth: w_f of the second-order filter [rad/s]; absent means 2 k, which
            makes C(s) = k w_f / (s^2 + w_f s + k w_f) a Butterworth low-pass.
        eta2m: include eta2m = H_m^-1 H_um sigma2 in the control law.
        omega_range: [low, high] of the input gain omega the checks must cover [-].
    """

    a_m_block: list[list[float]] = field(default_factory=lambda: [[0.0, 1.0], [-1.0, -1.4]])
    k: float = 50.0
    adaptation_period: float = 0.01
    filter: str = "integrator"
    filter_bandwidth: float | None = None
    eta2m: bool = True
    omega_range: list[float] = field(default_factory=lambda: [0.5, 2.0])


WholeBodyConfig = WholeBodyGains
"""``[controller.wbc]``: the weights and gains of ``qp_wbc`` (:class:`WholeBodyGains`)."""

TrunkLoopConfig = TrunkLoopGains
"""``[controller.trunk]``: the L1 loop on a legged robot's trunk task
(:class:`~wbc.legged.trunk_loop.TrunkLoopGains`), run by the L1 controllers when ``adaptive``."""


@dataclass(frozen=True)
class ControllerConfig:
    """What the controllers know and how they run.

    Attributes:
        expected_mass: m_hat, the object mass the controllers assume [kg].
        control_period: dt of the control loop [s].
        kpd: K_PD, (k, 2k) on the interleaved error [N/m, N s/m]; absent: the paper's
            [1000, 100] on every task axis.
        allocator: ``"jt"``, ``"qp_force"``, ``"qp_dynamics"`` or ``"pkg.module:Class"``.
        qp_solver: ``"proxsuite"`` or ``"qpsolvers:<name>"``.
        model_mass_error: relative error of the base and arm masses in the controllers'
            own model (0.1 = 10 % too heavy) [-]; used by model-based allocators.
        model_gravity_error: relative error of gravity in the controllers' model [-].
        l1: the L1 law.
    """

    expected_mass: float = 5.0
    control_period: float = 0.001
    kpd: list[list[float]] | None = None
    allocator: str = "jt"
    qp_solver: str = "proxsuite"
    model_mass_error: float = 0.0
    model_gravity_error: float = 0.0
    l1: L1Config = field(default_factory=L1Config)
    wbc: WholeBodyConfig = field(default_factory=WholeBodyConfig)
    trunk: TrunkLoopConfig = field(default_factory=TrunkLoopConfig)


TrunkConfig = TrunkSway
"""``[trunk]``: the trunk reference of a floating-base robot (:class:`TrunkSway`), a sway
about the start pose as in a trot; zero amplitudes hold the start pose."""

TerrainConfig = TerrainSpec
"""``[terrain]``: the ground a legged robot walks on (:class:`~robots.terrain.TerrainSpec`);
the default is flat. Both contact plants and the controller use the same ground."""

GaitConfig = GaitPlan
"""``[gait]``: how a legged robot's feet step (:class:`~wbc.legged.stepping.GaitPlan`); the
default stands."""


@dataclass(frozen=True)
class Scenario:
    """A complete scenario. ``controllers`` lists the ones ``l1wbc run`` runs by default."""

    name: str = "custom"
    description: str = ""
    controllers: list[str] = field(default_factory=lambda: ["pd", "l1pd"])
    duration: float = 10.0
    plant: PlantConfig = field(default_factory=PlantConfig)
    initial: InitialConfig = field(default_factory=InitialConfig)
    command: CommandConfig = field(default_factory=CommandConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    trunk: TrunkConfig = field(default_factory=TrunkConfig)
    gait: GaitConfig = field(default_factory=GaitConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)

    def to_dict(self) -> dict:
        """Plain-dict form (what ``metrics.json`` and the npz files store)."""
        return to_dict(self)

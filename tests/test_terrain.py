"""The ground's shapes (robots.terrain) and both contact plants on them: a box resting on
and sliding down a slope, against Coulomb's law."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from robots.contact_plant import ContactPlant
from robots.errors import ConfigError
from robots.terrain import Bumps, Flat, Slope, Steps, TerrainSpec, frame_of_normal, make_ground

G = 9.81
SLOPE = math.radians(20.0)
BOX_MASS = 10.0

GROUNDS = {
    "slope": Slope(start=0.3, blend=0.6, pitch=math.radians(15.0), roll=math.radians(-8.0)),
    "bumps": Bumps(start=0.3, blend=0.6, amplitude=0.05, wavelength=0.8, seed=3,
                   extent=[-1.0, 3.0, -1.0, 1.0]),
    "steps": Steps(start=0.5, rise=0.05, run=0.3, edge=0.05, count=3),
}


@pytest.mark.parametrize("name", sorted(GROUNDS))
def test_gradient_is_the_heights_derivative(name):
    ground, rng = GROUNDS[name], np.random.default_rng(1)
    x, y, e = rng.uniform(-0.5, 2.5, 200), rng.uniform(-0.8, 0.8, 200), 1e-6
    _, hx, hy = ground.height_gradient(x, y)
    fx = (ground.height(x + e, y) - ground.height(x - e, y)) / (2 * e)
    fy = (ground.height(x, y + e) - ground.height(x, y - e)) / (2 * e)
    assert np.max(np.abs(hx - fx)) < 1e-6 and np.max(np.abs(hy - fy)) < 1e-6


def test_slope_reaches_its_plane_and_bumps_their_amplitude():
    slope = GROUNDS["slope"]
    _, hx, hy = slope.height_gradient(np.array([0.0, 2.0]), np.array([0.4, 0.4]))
    assert hx[0] == hy[0] == 0.0 and slope.height(0.0, 0.4) == 0.0  # flat before start
    assert hx[1] == pytest.approx(math.tan(math.radians(15.0)), abs=1e-15)
    assert hy[1] == pytest.approx(math.tan(math.radians(-8.0)), abs=1e-15)
    gx, gy = np.meshgrid(np.linspace(1.0, 3.0, 300), np.linspace(-1.0, 1.0, 200))
    peak = np.max(np.abs(GROUNDS["bumps"].height(gx, gy)))  # (faded in by x = 0.9)
    assert 0.95 * 0.05 < peak <= 1.001 * 0.05
    steps = GROUNDS["steps"]
    assert steps.height(2.0, 0.0) == pytest.approx(0.15) and steps.height(0.4, 0.0) == 0.0


def test_frames_are_rotations_with_z_along_the_normal():
    x, y = np.linspace(-0.5, 2.5, 50), np.linspace(-0.8, 0.8, 50)
    for ground in GROUNDS.values():
        n, frame = ground.normal(x, y), ground.frame(x, y)
        _, hx, hy = ground.height_gradient(x, y)
        assert np.allclose(np.einsum("nji,njk->nik", frame, frame), np.eye(3), atol=1e-14)
        assert np.allclose(np.linalg.det(frame), 1.0, atol=1e-14)
        assert np.allclose(frame[:, :, 2], n, atol=1e-15)
        assert np.allclose(n[:, 0] + hx * n[:, 2], 0.0) and np.allclose(n[:, 1] + hy * n[:, 2], 0.0)
    assert np.array_equal(Flat().frame(0.3, -2.0), np.eye(3))
    assert np.array_equal(frame_of_normal(np.array([0.0, 0.0, 1.0])), np.eye(3))


@pytest.mark.parametrize("name", sorted(GROUNDS))
def test_closest_point_is_the_nearest_ground_point(name):
    """Centres 0-5 cm above the ground (a foot about to touch it), against a dense
    search: the Gauss-Newton point is at least as near as any sample, and c - p* is along
    the normal there (the optimality condition)."""
    ground, rng = GROUNDS[name], np.random.default_rng(2)
    centres = np.column_stack([rng.uniform(0.0, 2.0, 20), rng.uniform(-0.5, 0.5, 20),
                               rng.uniform(0.0, 0.05, 20)])
    centres[:, 2] += ground.height(centres[:, 0], centres[:, 1])
    points, normals, distance = ground.closest_point(centres)
    gx, gy = np.meshgrid(np.linspace(-0.3, 0.3, 301), np.linspace(-0.3, 0.3, 301))
    for c, p, n, d in zip(centres, points, normals, distance, strict=True):
        sx, sy = c[0] + gx.ravel(), c[1] + gy.ravel()
        sampled = np.sqrt((sx - c[0]) ** 2 + (sy - c[1]) ** 2
                          + (ground.height(sx, sy) - c[2]) ** 2).min()
        assert sampled - 2e-4 < d <= sampled + 1e-12
        assert np.linalg.norm(np.cross(c - p, n)) < 1e-6  # (linear convergence near edges)
        assert p[2] == pytest.approx(float(ground.height(p[0], p[1])), abs=1e-15)


def test_make_ground_reads_the_spec():
    assert make_ground(TerrainSpec()).flat
    slope = make_ground(TerrainSpec(kind="slope", pitch_deg=20.0, start=0.0, blend=0.5))
    assert slope.height(2.0, 0.0) == pytest.approx(math.tan(SLOPE) * 1.75)
    with pytest.raises(ConfigError, match="terrain.kind"):
        make_ground(TerrainSpec(kind="hills"))


def box_model() -> tuple[pin.Model, list[str]]:
    """A 0.4 x 0.3 x 0.2 m box of 10 kg on a free flyer, a contact frame at each bottom
    corner."""
    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(root, pin.Inertia.FromBox(BOX_MASS, 0.4, 0.3, 0.2),
                            pin.SE3.Identity())
    names = []
    for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
        names.append(f"corner{i}")
        model.addFrame(pin.Frame(names[-1], root, pin.SE3(np.eye(3),
                                 np.array([0.2 * sx, 0.15 * sy, -0.1])),
                                 pin.FrameType.OP_FRAME))
    return model, names


def box_on_slope(radius: float) -> tuple[Slope, np.ndarray, np.ndarray]:
    """(the 20 deg slope, the box's q0 resting on it, the downhill direction)."""
    ground = Slope(start=-100.0, blend=1.0, pitch=SLOPE, roll=0.0)
    rot = pin.utils.rotate("y", -SLOPE)
    q0 = np.zeros(7)
    q0[:3] = np.array([0.0, 0.0, float(ground.height(0.0, 0.0))]) + (0.1 + radius) * rot[:, 2]
    q0[3:7] = pin.Quaternion(rot).coeffs()
    return ground, q0, -rot[:, 0]


@pytest.mark.parametrize("radius", [0.0, 0.03])
@pytest.mark.parametrize("mu", [0.5, 0.2])
def test_box_on_a_slope_sticks_or_slides_by_coulomb(mu, radius):
    """mu > tan 20 deg: it stays (1e-9 m); mu < tan 20 deg: it slides down with
    g (sin - mu cos) (semi-implicit Euler's (1 + h/T) on 0.5 s, 0.01 %); the normal force
    is m g cos, the friction force m g sin or mu times the normal force."""
    model, names = box_model()
    ground, q0, downhill = box_on_slope(radius)
    plant = ContactPlant(model, names, q0, mu=mu, foot_radius=radius, ground=ground)
    for _ in range(500):
        plant.step(np.zeros(0), 1e-3)
    moved = (plant.state.q[:3] - q0[:3]) @ downhill
    report = plant.contact_report()
    accel = max(0.0, G * (math.sin(SLOPE) - mu * math.cos(SLOPE)))
    assert moved == pytest.approx(0.5 * accel * 0.5**2 * (1 + 5e-4 / 0.5), abs=1e-9,
                                  rel=1e-4)
    normal = BOX_MASS * G * math.cos(SLOPE)
    assert report.normal_force.sum() == pytest.approx(normal, rel=2e-4)
    friction = BOX_MASS * G * math.sin(SLOPE) if accel == 0.0 else mu * normal
    assert report.tangential_force[:, 0].sum() == pytest.approx(friction, rel=2e-4)
    assert np.allclose(report.force.sum(axis=0),
                       [friction * math.cos(SLOPE) - normal * math.sin(SLOPE), 0.0,
                        friction * math.sin(SLOPE) + normal * math.cos(SLOPE)], rtol=2e-4,
                       atol=2e-3)


BOX_URDF = """<robot name="box">
  <link name="base"><inertial><origin xyz="0 0 0"/><mass value="{mass}"/>
    <inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial></link>
  {corners}
</robot>"""
CORNER = """<link name="corner{i}"/>
  <joint name="fix{i}" type="fixed"><parent link="base"/><child link="corner{i}"/>
    <origin xyz="{x} {y} -0.1"/></joint>"""


def box_urdf(path) -> str:
    """The box of :func:`box_model` as a URDF (for MuJoCo's parser)."""
    corners = "\n  ".join(CORNER.format(i=i, x=0.2 * sx, y=0.15 * sy) for i, (sx, sy)
                          in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]))
    inertia = pin.Inertia.FromBox(BOX_MASS, 0.4, 0.3, 0.2).inertia
    path.write_text(BOX_URDF.format(mass=BOX_MASS, ixx=inertia[0, 0], iyy=inertia[1, 1],
                                    izz=inertia[2, 2], corners=corners))
    return path


@pytest.mark.parametrize("mu", [0.5, 0.2])
def test_mujoco_box_on_the_same_slope(mu, tmp_path):
    """MuJoCo on the slope's height field. Sticking: within its soft contacts' creep
    (0.2 mm), the normal force m g cos and the friction m g sin within 0.5 %. Sliding (its
    feet chatter, see robots.mujoco_plant): the distance within 2 %, and the mean friction
    mu times the mean normal force within 1 %."""
    from robots.mujoco_plant import MujocoContactPlant

    urdf = box_urdf(tmp_path / "box.urdf")
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    names = [f"corner{i}" for i in range(4)]
    ground, q0, downhill = box_on_slope(0.0)
    plant = MujocoContactPlant(model, names, q0, mu=mu, foot_radius=0.0, urdf=urdf,
                               ground=ground, ground_map=([-1.0, 1.0, -0.5, 0.5], 0.05))
    for _ in range(100):  # settle into the soft contact
        plant.step(np.zeros(0), 1e-3)
    start = plant.state.q[:3].copy()
    normal, friction = [], []
    for _ in range(400):
        plant.step(np.zeros(0), 1e-3)
        normal.append(plant.contact_report().normal_force.sum())
        friction.append(plant.contact_report().tangential_force[:, 0].sum())
    moved = (plant.state.q[:3] - start) @ downhill
    accel = max(0.0, G * (math.sin(SLOPE) - mu * math.cos(SLOPE)))
    if accel == 0.0:
        assert abs(moved) < 2e-4
        assert np.mean(normal) == pytest.approx(BOX_MASS * G * math.cos(SLOPE), rel=5e-3)
        assert np.mean(friction) == pytest.approx(BOX_MASS * G * math.sin(SLOPE), rel=5e-3)
    else:  # from the speed it had after the settling 0.1 s
        assert moved == pytest.approx(0.5 * accel * (0.5**2 - 0.1**2), rel=0.02)
        assert np.mean(friction) == pytest.approx(mu * np.mean(normal), rel=0.01)


def test_the_viewer_draws_the_ground_it_was_walked_on():
    """The replay's mesh of a lane's ground: on the function's heights (shifted with the
    lane), two triangles per grid cell, every index valid; a flat or old log has none."""
    from types import SimpleNamespace

    from robots.viz.scene import _ground_of, terrain_mesh

    ground = GROUNDS["bumps"]
    vertices, faces = terrain_mesh(ground, 0.0, 1.0, 0.7, 1.7, 1.2)
    np.testing.assert_allclose(vertices[:, 2],
                               ground.height(vertices[:, 0], vertices[:, 1] - 1.2), atol=1e-15)
    nx, ny = 41, 41  # 2.5 cm over 1 m
    assert vertices.shape == (nx * ny, 3) and faces.shape == (2 * (nx - 1) * (ny - 1), 3)
    assert faces.min() == 0 and faces.max() == nx * ny - 1
    spec = {"kind": "slope", "start": 0.3, "blend": 0.6, "pitch_deg": 15.0, "roll_deg": 0.0,
            "amplitude": 0.05, "wavelength": 0.8, "edge": 0.05, "count": 4, "seed": 0,
            "extent": [-1.0, 3.0, -1.0, 1.0], "resolution": 0.02}
    shaped = _ground_of(SimpleNamespace(scenario={"terrain": spec}))
    assert shaped.height(2.0, 0.0) == pytest.approx(math.tan(math.radians(15.0)) * 1.4)
    assert _ground_of(SimpleNamespace(scenario={"terrain": {**spec, "kind": "flat"}})) is None
    assert _ground_of(SimpleNamespace(scenario={})) is None

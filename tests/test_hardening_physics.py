"""Physics that cannot be silently wrong: a floating base without feet, contacts on a
robot held by its root, unphysical URDF inertials, the URDF parser's own errors, and a
model too large to allocate are refused before anything runs (issue 20, classes
"Silently wrong" and "Resources")."""

from __future__ import annotations

import resource
from pathlib import Path

import pytest

from robots.urdf_checks import MAX_DOF, MAX_LINKS, MAX_ROBOT_FILE_BYTES
from tests.cli_helpers import installed, one_error_line, tree, write_arm

FLOATING = "robot.contact_frames = []: a free_flyer root (robot.root_joint = 'free_flyer') " \
           "needs the frames that stand on the ground"


@pytest.mark.parametrize(("scenario", "override"), [
    ("b1z1-reach", "robot.contact_frames=[]"),
    ("z1-rail-reach", 'robot.root_joint="free_flyer"'),
])
@pytest.mark.parametrize("command", ["run", "check"])
def test_a_floating_base_without_contacts_is_refused_before_the_run(
        scenario: str, override: str, command: str, tmp_path: Path) -> None:
    extra = ["--controller", "pd", "--out", "res"] if command == "run" else []
    result = installed(command, scenario, "--set", override, *extra, cwd=tmp_path)
    one_error_line(result, FLOATING)
    assert result.stdout == "" and tree(tmp_path) == set()


@pytest.mark.parametrize(("scenario", "override", "needle"), [
    ("z1-rail-reach", 'robot.contact_frames=["gripperStator"]',
     "robot.contact_frames = ['gripperStator']: stand a legged robot's trunk on the ground: "
     "they need robot.root_joint = 'free_flyer' (it is 'prismatic_x'"),
    ("b1z1-reach", 'robot.contact_frames=["universe", "FL_foot", "FR_foot", "RL_foot"]',
     "robot.contact_frames[0] = 'universe': is fixed to the world, not a foot"),
    ("z1-rail-reach", 'robot.tool_frame="universe"',
     "robot.tool_frame = 'universe': is fixed to the world: no joint of the robot moves it"),
])
def test_contacts_and_tools_that_cannot_be_what_they_say_are_refused(
        scenario: str, override: str, needle: str, tmp_path: Path) -> None:
    """Variants: feet on a robot its root joint holds up, a foot or a tool on the world."""
    result = installed("run", scenario, "--controller", "pd", "--set", override, "--out",
                       "res", cwd=tmp_path)
    one_error_line(result, needle)
    assert tree(tmp_path) == set()


@pytest.mark.parametrize(("inertial", "needle"), [
    ({"mass": "nan"}, "link 'l2': <inertial> <mass value> 'nan' is not a finite number"),
    ({"mass": "-1.5"}, "link 'l2': <inertial> mass -1.5 kg is negative"),
    ({"ixx": "nan"}, "link 'l2': <inertial> <inertia ixx> 'nan' is not a finite number"),
    ({"mass": "inf"}, "link 'l2': <inertial> <mass value> 'inf' is not a finite number"),
    ({"mass": "heavy"}, "link 'l2': <inertial> <mass value> 'heavy' is not a finite "
                        "number"),
    ({"ixx": "0.02"}, "link 'l2': <inertia> violates the triangle inequality"),
    ({"ixy": "0.05"}, "link 'l2': <inertia> is not positive definite"),
    ({"mass": "0"}, "link 'l2': <inertial> mass is 0 kg but its inertia is not zero"),
])
def test_every_inertial_of_a_urdf_is_checked(inertial: dict[str, str], needle: str,
                                             tmp_path: Path) -> None:
    write_arm(tmp_path, **inertial)
    before = tree(tmp_path)
    for command in (["check", "arm.toml"], ["run", "arm.toml", "--out", "res"]):
        result = installed(*command, cwd=tmp_path)
        one_error_line(result, f"robot.urdf = 'arm.urdf': {needle}")
    assert tree(tmp_path) == before


def test_the_arm_with_a_sound_inertial_runs(tmp_path: Path) -> None:
    write_arm(tmp_path)
    result = installed("run", "arm.toml", "--out", "res", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "res" / "pd.npz").is_file()


@pytest.mark.parametrize(("geometry", "needle"), [
    ('<box size="abc"/>', "Unable to parse component [abc] to a double"),
    ('<cylinder radius="x" length="1"/>', "radius [x] is not a valid float"),
])
def test_what_the_urdf_parser_reports_and_skips_is_one_error(geometry: str, needle: str,
                                                             tmp_path: Path) -> None:
    """urdfdom prints these to stderr, drops the element and loads the rest."""
    write_arm(tmp_path, geometry=geometry)
    result = installed("check", "arm.toml", cwd=tmp_path)
    one_error_line(result, "robot.urdf = 'arm.urdf': is not a valid URDF: the URDF parser "
                           "reports: ")
    assert needle in result.stderr and "at line" not in result.stderr


def _chain(joints: int) -> str:
    """``joints`` revolute joints in a chain, links of 1 kg."""
    link = ('<link name="c{i}"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" '
            'izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>\n')
    joint = ('<joint name="cj{i}" type="revolute"><parent link="{parent}"/><child '
             'link="c{i}"/><origin xyz="0 0 0.01"/><axis xyz="0 1 0"/><limit effort="10" '
             'velocity="1" lower="-1" upper="1"/></joint>\n')
    return "".join(link.format(i=i) + joint.format(i=i, parent=f"c{i - 1}" if i else "tool")
                   for i in range(joints))


def _memory_cap() -> None:
    """At most 4 GB of address space: an unbounded model would fail, not eat the host."""
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


@pytest.mark.parametrize(("extra", "needle"), [
    (_chain(600), f"has 603 degrees of freedom; at most {MAX_DOF} are loaded"),
    (_chain(MAX_DOF - 2), f"has {MAX_DOF + 1} degrees of freedom"),
    ("".join(f'<link name="f{i}"/><joint name="fj{i}" type="fixed"><parent link="tool"/>'
             f'<child link="f{i}"/></joint>\n' for i in range(MAX_LINKS)),
     f"has {MAX_LINKS + 5} links; at most {MAX_LINKS} are loaded"),
    ("<!-- " + "x" * MAX_ROBOT_FILE_BYTES + " -->\n",
     f"bytes, more than the {MAX_ROBOT_FILE_BYTES} (4 MiB) a robot description may have"),
])
def test_a_model_too_large_is_refused_before_it_is_built(extra: str, needle: str,
                                                         tmp_path: Path) -> None:
    """600 joints once made ``check`` allocate more than 24 GB (Pinocchio's Data grows
    with the cube of a chain's joints); fixed links and the file's size are bounded too."""
    write_arm(tmp_path, extra=extra)
    result = installed("check", "arm.toml", cwd=tmp_path, timeout=60, preexec_fn=_memory_cap)
    one_error_line(result, "robot.urdf = 'arm.urdf': has ")
    assert needle in result.stderr, result.stderr

"""Running the installed ``l1wbc`` the way a user does, for the hardening tests
(``tests/test_hardening_*.py``): a subprocess, from a folder of the test's own, with the
exit code, stdout and stderr kept; and what a check of "one clear message, nothing
written" looks like."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from scenarios import cli

ROOT = Path(__file__).resolve().parent.parent
L1WBC = [sys.executable, "-m", "scenarios"]
EXE = Path(sys.executable).parent / "l1wbc"
"""The console script the package installs."""
FAST = ["--controller", "pd", "--set", "duration=0.05"]


def l1wbc(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m scenarios ARGS`` from ``cwd`` (the source tree first on the path)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([*L1WBC, *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, env=env)


def installed(*args: str, cwd: Path, timeout: float = 240, env: dict | None = None,
              preexec_fn: Callable[[], None] | None = None) -> subprocess.CompletedProcess:
    """The installed ``l1wbc`` (the console script), run from ``cwd``."""
    return subprocess.run([str(EXE), *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, env={**os.environ, **(env or {})},
                          preexec_fn=preexec_fn)


def file_size_limit(limit: int) -> Callable[[], None]:
    """A ``preexec_fn`` that sets ``RLIMIT_FSIZE`` (``ulimit -f``) to ``limit`` bytes: a
    write beyond it fails with EFBIG (Python ignores SIGXFSZ)."""
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


def tree(root: Path) -> set[str]:
    """Every path under ``root``, relative to it."""
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for a folder)."""
    return {str(p.relative_to(root)): None if p.is_dir() else p.read_bytes()
            for p in sorted(root.rglob("*"))}


def one_error_line(result: subprocess.CompletedProcess, needle: str,
                   code: int = cli.EXIT_BAD_INPUT) -> None:
    """Exit ``code``, and stderr is one ``l1wbc: error:`` line containing ``needle``,
    without a traceback or an internal error."""
    assert result.returncode == code, result.stderr
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("l1wbc: error: "), \
        result.stderr
    assert needle in result.stderr, result.stderr


ARM_URDF = """<robot name="arm">
  <link name="base"><inertial><mass value="2"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit effort="50" velocity="5" lower="-3" upper="3"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="0.004"
    iyy="0.004" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.03" length="0.2"/>
    </geometry></visual></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2" rpy="0 -0.6 0"/><axis xyz="0 1 0"/>
    <limit effort="50" velocity="5" lower="-3" upper="3"/></joint>
  <link name="l2"><inertial><origin xyz="0.15 0 0"/><mass value="{mass}"/>
    <inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="{ixy}" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.15 0 0"/><geometry>{geometry}</geometry></visual></link>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0" rpy="0 1.2 0"/><axis xyz="0 1 0"/>
    <limit effort="50" velocity="5" lower="-3" upper="3"/></joint>
  <link name="l3"><inertial><origin xyz="0.1 0 0"/><mass value="0.5"/><inertia ixx="0.0005"
    iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><sphere radius="0.03"/></geometry></visual>
  </link>
  <joint name="jt" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0.2 0 0"/></joint>
  <link name="tool"/>
{extra}</robot>
"""
"""A 3-joint arm on a fixed base (yaw, pitch, pitch; tool 0.2 m past the last joint), with
box, cylinder and sphere visuals; ``{mass}``, ``{ixx}``, ... set the inertial of ``l2``."""
ARM_SCENARIO = """name = "arm"
controllers = ["pd"]
duration = 0.05
[robot]
kind = "urdf"
urdf = "{urdf}"
tool_frame = "tool"
[command]
delta = [0.02, 0.0, 0.02]
"""


def write_arm(folder: Path, urdf: str = "arm.urdf", mass: str = "1", ixx: str = "0.001",
              iyy: str = "0.008", izz: str = "0.008", ixy: str = "0", extra: str = "",
              geometry: str = '<box size="0.3 0.05 0.05"/>') -> Path:
    """Write ``arm.toml`` into ``folder`` and the arm's URDF at ``folder / urdf`` (the
    scenario names it by that relative path, so run it from ``folder``); returns the
    scenario file."""
    (folder / urdf).parent.mkdir(parents=True, exist_ok=True)
    (folder / urdf).write_text(ARM_URDF.format(mass=mass, ixx=ixx, iyy=iyy, izz=izz,
                                               ixy=ixy, extra=extra, geometry=geometry))
    scenario = folder / "arm.toml"
    scenario.write_text(ARM_SCENARIO.format(urdf=urdf))
    return scenario


def written_run(root: Path, scenario: str) -> Path:
    """The folder ``l1wbc run SCENARIO`` writes into ``root/res`` (pd, 0.05 s)."""
    result = installed("run", scenario, *FAST, "--out", "res", cwd=root)
    assert result.returncode == 0, result.stderr
    return root / "res"


def forge_log(run_dir: Path, folder: Path, scenario: dict | None = None,
              arrays: dict | None = None, meta: dict | None = None) -> Path:
    """A copy of ``run_dir``'s ``pd.npz`` in the new ``folder``, with scenario fields,
    arrays and log-meta fields replaced (a run log as a user, or an attacker, might edit
    it); returns ``folder``."""
    import json

    import numpy as np

    folder.mkdir(parents=True)
    with np.load(run_dir / "pd.npz") as data:
        stored = {name: data[name] for name in data.files if name != "meta"}
        record = json.loads(str(data["meta"]))
    record["scenario"].update(scenario or {})
    record["meta"].update(meta or {})
    stored.update(arrays or {})
    np.savez(folder / "pd.npz", meta=np.array(json.dumps(record)), **stored)
    return folder


UNTUNED_ARM = '''name = "arm"
controllers = ["l1pd"]
duration = 4.0

[robot]
kind = "urdf"
urdf = "{urdf}"
tool_frame = "{tool}"

[plant]
object_mass = 2.0

[command]
delta = [0.05, 0.0, 0.03]
t_start = 0.5
t_end = 1.5

[controller]
expected_mass = 1.0

[controller.l1]
k = 150.0
'''
"""A fixed-base arm of example-robot-data from its neutral pose with the URDF scenarios'
gains (K = 150, a 2 kg object expected at 1 kg): docs/robots.md's untuned arms."""


def untuned_arm(folder: Path, urdf: str, tool: str) -> Path:
    """:data:`UNTUNED_ARM` for ``urdf`` and its ``tool`` frame, written as arm.toml."""
    path = folder / "arm.toml"
    path.write_text(UNTUNED_ARM.format(urdf=urdf, tool=tool))
    return path

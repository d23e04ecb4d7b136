"""``sweep --resume`` refuses a folder whose rows came from other bytes of a file the cases
load (the robot's URDF, a plug-in allocator's module), naming the file, and touches
nothing; unchanged files resume (class "Data integrity")."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from scenarios.sweep.inputs import case_files
from scenarios.sweep.spec import load_sweep
from tests.cli_helpers import ROOT, installed, one_error_line, snapshot, write_arm

SWEEP = """name = "arm-sweep"
base = "arm.toml"
controllers = ["pd", "pd@my_alloc.py:SmoothEffortAllocator"]
[set]
duration = 0.02
[[axis]]
key = "command.delta"
values = [[0.02, 0.0, 0.02]]
"""


def _project(folder: Path) -> Path:
    write_arm(folder)
    shutil.copy(ROOT / "examples" / "custom_allocator.py", folder / "my_alloc.py")
    (folder / "sw.toml").write_text(SWEEP)
    return folder


def _rows(folder: Path) -> dict:
    """The sweep folder's files but its ``.lock`` (which names the pid that last held it)."""
    return {k: v for k, v in snapshot(folder / "out").items() if k != ".lock"}


def _sweep(folder: Path, *extra: str):
    return installed("sweep", "sw.toml", "--out", "out", "--workers", "1", "--no-progress",
                     *extra, cwd=folder)


def test_the_digest_covers_the_urdf_and_the_plug_in(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(_project(tmp_path))
    sweep = load_sweep("sw.toml")
    assert set(sweep.inputs) == {str(tmp_path / "arm.urdf"), str(tmp_path / "my_alloc.py")}
    assert case_files(sweep.cases[0].scenario) == {tmp_path / "arm.urdf",
                                                   tmp_path / "my_alloc.py"}
    before = sweep.digest
    (tmp_path / "my_alloc.py").write_text((tmp_path / "my_alloc.py").read_text() + "\n# x\n")
    assert load_sweep("sw.toml").digest != before  # one byte more in the plug-in


@pytest.mark.parametrize("changed", ["arm.urdf", "my_alloc.py"])
def test_resume_refuses_rows_of_other_file_bytes(changed: str, tmp_path: Path) -> None:
    project = _project(tmp_path)
    first = _sweep(project)
    assert first.returncode == 0, first.stderr
    path = project / changed
    text = path.read_text()
    path.write_text(text.replace('<mass value="0.5"/>', '<mass value="0.6"/>')
                    if changed.endswith(".urdf") else text + "\n# edited\n")
    before = _rows(project)
    one_error_line(_sweep(project, "--resume"), f"{path} had other contents: restore it or "
                                                "use another --out")
    assert _rows(project) == before
    path.write_text(text)  # restored: the sweep resumes, with nothing left to run
    again = _sweep(project, "--resume")
    assert again.returncode == 0, again.stderr

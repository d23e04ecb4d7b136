"""Names read from files become paths only once checked as names: nothing is written
outside the output folder (issue 20, class "Security"; issue "Hardening", class 1)."""

from __future__ import annotations

from pathlib import Path

import pytest

from scenarios import cli
from tests.cli_helpers import (
    FAST,
    forge_log,
    installed,
    one_error_line,
    snapshot,
    tree,
    write_arm,
    written_run,
)

# --- class 1: files outside the output folder ------------------------------------------------


@pytest.mark.parametrize("name", ["../escape", "/tmp/l1wbc-escape", "", ".hidden", "a/b",
                                  "x" * 101])
def test_unsafe_names_are_refused_and_nothing_is_written(name: str, tmp_path: Path,
                                                         capsys) -> None:
    work = tmp_path / "work"
    work.mkdir()
    before = tree(tmp_path)
    code = cli.main(["run", "paper-fig4", *FAST, "--set", f'name="{name}"', "--out",
                     str(work / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("l1wbc: error: name = ") and "Traceback" not in err
    assert tree(tmp_path) == before
    assert not Path("/tmp/l1wbc-escape.png").exists()


# --- names read from files: a run log's scenario name, a robot's name in the mesh cache -------


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A folder ``l1wbc run`` wrote (paper-fig4, pd, 0.05 s)."""
    return written_run(tmp_path_factory.mktemp("written"), "paper-fig4")


@pytest.mark.parametrize("name", ["../../../x", "ABSOLUTE", "..", "a/b", ".hidden", "x" * 101])
def test_plot_refuses_a_run_log_whose_scenario_name_is_a_path(name: str, run_dir: Path,
                                                              tmp_path: Path) -> None:
    (tmp_path / "abs").mkdir()  # where an absolute name would put its figures
    name = str(tmp_path / "abs" / "x") if name == "ABSOLUTE" else name
    forged = forge_log(run_dir, tmp_path / "a" / "b" / "c" / "res", scenario={"name": name})
    before = snapshot(tmp_path)
    result = installed("plot", "res", cwd=forged.parent)
    one_error_line(result, f"scenario.name = {name[:60]!r}"[:-1])
    assert "(in pd.npz) names the figures" in result.stderr
    assert snapshot(tmp_path) == before  # no PNG anywhere: not in RUN_DIR, not outside it
    assert result.stdout == ""


def test_plot_refuses_a_scenario_name_that_is_not_a_string(run_dir: Path,
                                                          tmp_path: Path) -> None:
    forged = forge_log(run_dir, tmp_path / "res", scenario={"name": ["..", "x"]})
    before = snapshot(tmp_path)
    one_error_line(installed("plot", "res", "--out", "png", cwd=tmp_path),
                   "scenario.name = ['..', 'x']")
    assert snapshot(tmp_path) == before and forged.is_dir()


def test_a_robot_named_by_a_relative_path_keeps_its_mesh_cache_entry_in_the_cache(
        tmp_path: Path) -> None:
    """The robot of a URDF given as ``../../robots/arm.urdf`` is named after that path;
    its mesh-cache entry once landed next to the URDF (outside the cache folder)."""
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    write_arm(work, urdf="../../robots/arm.urdf")
    before = tree(tmp_path)
    result = installed("run", "arm.toml", "--out", "res", "--html", "arm.html", cwd=work,
                       env={"L1WBC_CACHE_DIR": str(tmp_path / "cache")})
    assert result.returncode == 0, result.stderr
    new = tree(tmp_path) - before
    outside = {p for p in new if not p.startswith(("a/b/res", "cache"))} - {
        "a/b/arm.html"}
    assert not outside, outside
    entries = list((tmp_path / "cache" / "meshes").iterdir())
    assert len(entries) == 1 and entries[0].name.startswith("_.._robots_arm.urdf-")

"""Results appear whole or not at all, a user's files are never overwritten, and two
commands never share an output folder (issue 20, class "Data integrity"; issue
"Hardening", class 2)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from scenarios import cli
from scenarios.output import MARKER
from tests.cli_helpers import (
    FAST,
    L1WBC,
    ROOT,
    installed,
    l1wbc,
    one_error_line,
    snapshot,
    tree,
    write_arm,
)

# --- class 2: results appear whole, and a user's files are never overwritten ---------------


def test_a_user_folder_is_never_overwritten(tmp_path: Path, capsys) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    assert cli.main(["run", "paper-fig4", *FAST, "--out", str(out)]) == 2
    assert "holds files l1wbc did not write" in capsys.readouterr().err
    assert tree(out) == {"notes.txt"} and (out / "notes.txt").read_text() == "my notes"


def test_a_rerun_killed_mid_run_leaves_the_old_result_whole(tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = l1wbc("run", "paper-fig4", "--controller", "pd", "--set", "duration=0.2",
                  "--out", str(out), cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    old = json.loads((out / MARKER).read_text())
    old_files = tree(out)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([*L1WBC, "run", "paper-fig4", "--controller", "pd", "--controller",
                             "l1pd", "--set", "duration=10.0", "--out", str(out)], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    staging = list(tmp_path.glob(".out.l1wbc-partial-*"))
    deadline = time.monotonic() + 60
    while not staging and time.monotonic() < deadline:  # the run has started writing
        time.sleep(0.2)
        staging = list(tmp_path.glob(".out.l1wbc-partial-*"))
    time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert staging, "the run never created its staging folder"
    assert json.loads((out / MARKER).read_text())["run_id"] == old["run_id"]
    assert tree(out) == old_files  # the old result, whole: no file of the killed run
    third = l1wbc("run", "paper-fig4", "--controller", "pd", "--set", "duration=0.2",
                  "--out", str(out), cwd=tmp_path)
    assert third.returncode == 0, third.stderr
    assert json.loads((out / MARKER).read_text())["run_id"] != old["run_id"]
    assert not list(tmp_path.glob(".out.l1wbc-*"))  # the killed run's staging is gone


def test_run_json_says_which_run_wrote_what(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert cli.main(["run", "paper-fig4", *FAST, "--out", str(out)]) == 0
    record = json.loads((out / MARKER).read_text())
    assert record["tool"] == "l1wbc" and record["controllers"] == ["pd"]
    assert set(record["files"]) | {MARKER} == tree(out)
    scenario = json.loads((out / "scenario.json").read_text())
    assert scenario["controllers"] == ["pd"]  # the controllers actually run


# --- one command per output folder; a run and a sweep never take each other's folders ------


def test_a_second_run_into_a_busy_folder_is_refused_and_the_first_keeps_its_results(
        tmp_path: Path) -> None:
    """Two ``l1wbc run`` into one ``--out``: the second once deleted the first's staging
    folder, and the first exited 4 with its results lost."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    first = subprocess.Popen([*L1WBC, "run", "paper-fig4", "--controller", "pd", "--set",
                              "duration=4.0", "--out", "out"], cwd=tmp_path, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".out.l1wbc-partial-*")) and time.monotonic() < deadline:
        time.sleep(0.1)
    staging = list(tmp_path.glob(".out.l1wbc-partial-*"))
    assert staging, "the first run never created its staging folder"
    second = installed("run", "paper-fig4", *FAST, "--out", "out", cwd=tmp_path)
    one_error_line(second, f"is in use by another l1wbc run (pid {first.pid})")
    assert staging[0].is_dir()  # the first run's staging folder is untouched
    _, err = first.communicate(timeout=120)
    assert first.returncode == 0, err
    record = json.loads((tmp_path / "out" / MARKER).read_text())
    assert record["run_id"].startswith(f"{first.pid}-") and (tmp_path / "out" / "pd.npz").is_file()
    assert not [p for p in tree(tmp_path) if ".l1wbc-" in p]  # no staging, no lock left


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory) -> Path:
    """A folder a finished one-row sweep wrote."""
    root = tmp_path_factory.mktemp("swept")
    (root / "tiny.toml").write_text(
        'name = "tiny"\nbase = "paper-fig4"\ncontrollers = ["pd"]\n[set]\nduration = 0.05\n'
        '[[axis]]\nkey = "plant.object_mass"\nvalues = [2.5]\n')
    result = installed("sweep", "tiny.toml", "--out", "sw", "--workers", "1", "--no-progress",
                       cwd=root)
    assert result.returncode == 0, result.stderr
    return root


def test_a_run_refuses_a_sweep_s_folder_touching_nothing(sweep_dir: Path) -> None:
    before = snapshot(sweep_dir)
    result = installed("run", "paper-fig4", *FAST, "--out", "sw", cwd=sweep_dir)
    one_error_line(result, "holds the results of an l1wbc sweep (sweep.json); a run does "
                           "not replace them")
    assert snapshot(sweep_dir) == before


@pytest.mark.parametrize("kind", ["foreign", "run"])
def test_a_sweep_refuses_a_foreign_or_a_run_s_folder_touching_nothing(
        kind: str, sweep_dir: Path, tmp_path: Path) -> None:
    """A folder of the user's (their own ``.lock`` and an empty ``workers.log``: once
    overwritten and deleted), and, a variant, a folder ``l1wbc run`` wrote."""
    out = tmp_path / "out"
    if kind == "foreign":
        out.mkdir()
        (out / ".lock").write_text("my lock\n")
        (out / "workers.log").write_text("")
        needle = "holds files an l1wbc sweep did not write (no sweep.json)"
    else:
        assert installed("run", "paper-fig4", *FAST, "--out", "out",
                         cwd=tmp_path).returncode == 0
        needle = "holds the results of an l1wbc run (run.json); a sweep does not replace"
    before = snapshot(tmp_path)
    result = installed("sweep", str(sweep_dir / "tiny.toml"), "--out", "out", "--workers",
                       "1", "--no-progress", cwd=tmp_path)
    one_error_line(result, needle)
    assert snapshot(tmp_path) == before and result.stdout == ""


# --- the mesh cache: an entry that does not read back whole is rebuilt ------------------------


@pytest.mark.parametrize("damage", ["truncate", "metadata", "garbage"])
def test_a_bad_mesh_cache_entry_is_rebuilt(damage: str, tmp_path: Path) -> None:
    """A truncated entry (or one with wrong metadata) once made every later ``--html``
    exit 3 until the user deleted it."""
    import numpy as np

    write_arm(tmp_path)
    env = {"L1WBC_CACHE_DIR": str(tmp_path / "cache")}
    html = ["run", "arm.toml", "--out", "res", "--html", "arm.html"]
    assert installed(*html, cwd=tmp_path, env=env).returncode == 0
    (entry,) = (tmp_path / "cache" / "meshes").iterdir()
    good = entry.read_bytes()
    if damage == "truncate":
        entry.write_bytes(good[: len(good) // 2])
    elif damage == "metadata":
        with np.load(entry) as data:
            arrays = {k: data[k] for k in data.files if k != "meta"}
        np.savez(entry, meta=np.array(json.dumps({"version": 2, "parts": [{"kind": "box"}]})),
                 **arrays)
    else:
        entry.write_bytes(b"not an npz")
    again = installed(*html, cwd=tmp_path, env=env)
    assert again.returncode == 0, again.stderr
    assert "visualization failed" not in again.stderr
    assert (tmp_path / "arm.html").stat().st_size > 100_000
    assert entry.read_bytes() != good[: len(good) // 2] and np.load(entry)["meta"].size == 1
    assert [p.name for p in entry.parent.iterdir()] == [entry.name]  # no temporary file

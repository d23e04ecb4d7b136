"""Sweep input bounds and folder integrity (issue 8, classes 6 and 7).

Class 6: every count, size and integer of a sweep file is bounded before anything is
allocated, with the key named. Class 7: a corrupt part file, ``results.parquet`` or
``sweep.json`` is quarantined (not a traceback) and its rows computed again; part files
another sweep wrote are never merged or deleted; a second sweep on a folder is refused.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from scenarios.cli import main
from scenarios.schema import ScenarioError
from scenarios.sweep import limits, store
from scenarios.sweep.spec import parse_sweep

ROOT = Path(__file__).resolve().parents[1]
TINY = ('name = "tiny"\nbase = "paper-fig4"\ncontrollers = ["pd"]\n[set]\nduration = 0.2\n'
        '[[axis]]\nkey = "plant.object_mass"\nvalues = [2.5, 5.0]\n')


def _raw(**extra) -> dict:
    raw = {"base": "paper-fig4", "controllers": ["pd"], "set": {"duration": 0.5},
           "axis": [{"key": "plant.object_mass", "values": [2.5]}]}
    raw.update(extra)
    return raw


# --- class 6: bounds -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "key", "needle"),
    [
        ({"axis": [{"key": "noise.seed", "values": [2**63]}]}, "axis[0].values[0] (noise.seed)",
         "does not fit a 64-bit integer"),
        ({"axis": [{"key": "noise.seed", "values": [-(2**63) - 1]}]},
         "axis[0].values[0] (noise.seed)", "does not fit a 64-bit integer"),
        ({"axis": [{"key": "faults.sensor_delay_steps", "low": 0.0, "high": 1e30}],
          "sampling": {"n": 2}}, "axis[0].high", "does not fit a 64-bit integer"),
        ({"set": {"duration": 0.5, "noise.seed": 2**64}}, "set.noise.seed",
         "does not fit a 64-bit integer"),
        ({"axis": [{"key": "plant.object_mass", "low": 1.0, "high": 2.0}],
          "sampling": {"n": 2, "seed": 2**63}}, "sampling.seed", "0..9223372036854775807"),
        ({"axis": [{"key": "plant.object_mass", "low": 1.0, "high": 2.0}],
          "sampling": {"n": 2, "seed": -1}}, "sampling.seed", "0..9223372036854775807"),
        ({"timeout_s": float("inf")}, "timeout_s", "finite"),
        ({"timeout_s": float("nan")}, "timeout_s", "finite"),
        ({"timeout_s": 0}, "timeout_s", "finite"),
        ({"timeout_s": -1.0}, "timeout_s", "finite"),
        ({"timeout_s": 1e9}, "timeout_s", "finite"),
        ({"axis": [{"key": "plant.object_mass", "low": 1.0, "high": 2.0}],
          "sampling": {"n": 10**9}}, "sampling.n", "at most 100,000 samples"),
        ({"axis": [{"key": "plant.object_mass", "start": 1.0, "stop": 2.0, "num": 10**9}]},
         "axis[0].num", "at most 100,000 values"),
        ({"axis": [{"key": "plant.object_mass", "start": 1.0, "stop": 2.0, "num": 1000},
                   {"key": "disturbance.amplitude", "start": 0.0, "stop": 1.0, "num": 1000}]},
         "axis", "at most 100,000 cases"),
        ({"axis": [{"key": "plant.object_mass", "start": 1.0, "stop": 2.0, "num": 1000},
                   {"key": "disturbance.amplitude", "low": 0.0, "high": 1.0}],
          "sampling": {"n": 1000}}, "axis", "at most 100,000 cases"),
        ({"controllers": ["pd"] * 65}, "controllers", "at most 64 controllers"),
        ({"axis": [{"key": "plant.object_mass", "values": [2.5]}] * 33}, "axis",
         "at most 32 axes"),
        ({"name": "x" * 201}, "name", "longer than 200"),
        ({"axis": [{"key": "controller.allocator", "values": ["j" * 5000]}]},
         "axis[0].values[0] (controller.allocator)", "longer than 4096"),
    ])
def test_sizes_and_integers_are_bounded_before_anything_is_built(change, key, needle):
    started = time.monotonic()
    with pytest.raises(ScenarioError) as info:
        parse_sweep(_raw(**change))
    assert info.value.key == key, info.value
    assert needle in info.value.reason, info.value
    assert time.monotonic() - started < 2.0  # rejected before allocating or validating


def test_the_largest_int64_is_still_accepted():
    sweep = parse_sweep(_raw(axis=[{"key": "noise.seed", "values": [limits.INT64_MAX]}]))
    assert sweep.cases[0].params["noise.seed"] == 2**63 - 1
    assert parse_sweep(_raw(timeout_s=limits.MAX_TIMEOUT_S)).timeout_s == limits.MAX_TIMEOUT_S


def test_a_seed_of_2_63_exits_2_at_validation_without_a_traceback(tmp_path):
    path = tmp_path / "seed.toml"
    path.write_text('base = "paper-fig4"\ncontrollers = ["pd"]\n[set]\nduration = 0.5\n'
                    '[[axis]]\nkey = "noise.seed"\nvalues = [1, 9223372036854775808]\n')
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "scenarios", "sweep", str(path), "--out",
                             str(out)], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert result.stderr.startswith("l1wbc: error: axis[0].values[1] (noise.seed) = "
                                    "9223372036854775808: does not fit a 64-bit integer")
    assert not out.exists()


def test_a_huge_or_non_utf8_sweep_file_is_one_message(tmp_path, capsys):
    big = tmp_path / "big.toml"
    big.write_text(TINY + "#" * (limits.MAX_FILE_BYTES + 1) + "\n")
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b'name = "\xff\xfe"\n')
    for path, needle in ((big, "a sweep file is at most"), (binary, "is not UTF-8")):
        assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and needle in err and err.startswith("l1wbc: error: sweep")


# --- class 7: the sweep folder ---------------------------------------------------------


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> tuple[Path, Path]:
    """A sweep file and a folder holding its complete results (2 rows)."""
    root = tmp_path_factory.mktemp("finished")
    path = root / "tiny.toml"
    path.write_text(TINY)
    out = root / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1",
                 "--no-progress"]) == 0
    return path, out


def _copy(finished: tuple[Path, Path], tmp_path: Path) -> tuple[Path, Path]:
    path, out = finished
    shutil.copytree(out, tmp_path / "out")
    return path, tmp_path / "out"


def _resume(path: Path, out: Path, capsys) -> tuple[int, str, str]:
    code = main(["sweep", str(path), "--out", str(out), "--resume", "--workers", "1",
                 "--no-progress"])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _truncate(path: Path) -> bytes:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return data[: len(data) // 2]


@pytest.mark.parametrize("which", ["results", "part", "manifest"])
def test_a_corrupt_file_is_quarantined_and_its_rows_computed_again(finished, tmp_path,
                                                                   capsys, which):
    path, out = _copy(finished, tmp_path)
    if which == "results":
        bad, ran, kept = out / "results.parquet", 2, 0
    elif which == "part":  # the rows, as a part file cut short by a full disk
        bad, ran, kept = out / "parts" / "part-20240101T000000-1-000000.parquet", 2, 0
        (out / "results.parquet").rename(bad)
    else:
        bad, ran, kept = out / "sweep.json", 0, 2
    content = _truncate(bad) if which != "manifest" else b'{"digest": "abc", "cas'
    bad.write_bytes(content)
    code, stdout, stderr = _resume(path, out, capsys)
    assert code == 0, stderr
    assert f"ran {ran} runs" in stdout and f"{kept} already done" in stdout
    assert "quarantine" in stderr and "unreadable" in stderr and "Traceback" not in stderr
    moved = list((out / "quarantine").iterdir())
    assert len(moved) == 1 and moved[0].name.endswith(bad.name)
    assert moved[0].read_bytes() == content  # moved aside, not deleted
    rows = store.read_results(out)
    assert len(rows) == 2 and set(rows["status"]) == {"ok"}
    assert not list((out / "parts").glob("part-*.parquet"))


@pytest.mark.parametrize("which", ["part", "results"])
def test_files_of_another_sweep_are_never_merged_or_deleted(finished, tmp_path, capsys,
                                                            which):
    path, out = _copy(finished, tmp_path)
    ours = out / "results.parquet"
    frame = pq.read_table(ours).to_pandas()
    frame["rms_error_mm"] = -1.0  # same rows, impossible values: must never be merged
    foreign = pa.Table.from_pandas(frame, preserve_index=False).replace_schema_metadata({})
    if which == "part":
        target = out / "parts" / "part-foreign.parquet"
        ours.unlink()
    else:
        target = ours
    pq.write_table(foreign, target)
    original = target.read_bytes()
    code, stdout, stderr = _resume(path, out, capsys)
    assert code == 0, stderr
    assert "ran 2 runs" in stdout and "not written by this sweep" in stderr
    if which == "part":  # left where it was, untouched
        assert target.read_bytes() == original
    else:  # ours replaces it, but it is kept
        moved = list((out / "quarantine").iterdir())
        assert len(moved) == 1 and moved[0].read_bytes() == original
    rows = store.read_results(out)
    assert len(rows) == 2 and (rows["rms_error_mm"] > 0).all()


def test_a_second_sweep_on_a_locked_folder_exits_2(finished, tmp_path, capsys):
    path, out = _copy(finished, tmp_path)
    def files() -> dict[str, bytes]:
        return {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()
                and p.name != ".lock"}

    before = files()
    with store.lock(out):  # as a running sweep holds it
        code, _, stderr = _resume(path, out, capsys)
    assert code == 2
    assert stderr.count("\n") == 1 and "is in use by another l1wbc sweep" in stderr
    assert files() == before


def test_sweep_plot_on_a_corrupt_manifest_is_one_message(finished, tmp_path, capsys):
    _, out = _copy(finished, tmp_path)
    (out / "sweep.json").write_text("[1, 2")
    assert main(["sweep-plot", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unreadable sweep.json" in err


def test_a_part_keeps_every_column_of_rows_with_different_metrics(tmp_path):
    """A pd row (no QP columns) and a QP row written in one part: both keep their columns
    (pyarrow's from_pylist alone takes the first row's keys and dropped the QP ones)."""
    writer = store.PartWriter(tmp_path, "digest")
    pd_row = {"case_id": "a", "controller": "pd", "rms_error_mm": 1.0, "status": "ok"}
    qp_row = {"case_id": "a", "controller": "pd@qp_force", "rms_error_mm": 2.0,
              "qp_failures": 3, "qp_iterations": 2.0, "status": "ok"}
    table = pq.read_table(writer.write([pd_row, qp_row]))
    rows = table.to_pylist()
    assert table.column_names == ["case_id", "controller", "rms_error_mm", "status",
                                  "qp_failures", "qp_iterations"]
    assert rows[1]["qp_failures"] == 3 and rows[1]["qp_iterations"] == 2.0
    assert rows[0]["qp_failures"] is None

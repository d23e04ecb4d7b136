"""Sweep engines: local vs Dask rows, failing cases, dying workers, kill + --resume, plots."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil
import pyarrow.parquet as pq
import pytest

from scenarios.cli import main
from scenarios.sweep.engine import run_sweep
from scenarios.sweep.plot import plot_sweep
from scenarios.sweep.spec import parse_sweep
from scenarios.sweep.store import read_manifest, read_results
from wbc.allocation import JacobianTranspose

ROOT = Path(__file__).resolve().parents[1]
SMALL = {
    "name": "small", "base": "paper-fig4", "controllers": ["pd", "l1pd"],
    "set": {"duration": 1.0, "disturbance.frequency": 1.0},
    "axis": [{"key": "plant.object_mass", "values": [2.5, 10.0]},
             {"key": "disturbance.amplitude", "low": 0.0, "high": 30.0}],
    "sampling": {"method": "lhs", "n": 2, "seed": 11},
}


def _values(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.drop(columns=["wall_time_s"]).reset_index(drop=True)


def test_dask_cluster_rows_equal_local_rows(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    sweep = parse_sweep(SMALL)
    run_sweep(sweep, tmp_path / "local", workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        run_sweep(sweep, tmp_path / "dask", engine="dask", scheduler=cluster.scheduler_address,
                  progress=False)
    local, dask = read_results(tmp_path / "local"), read_results(tmp_path / "dask")
    assert len(local) == 2 * 2 * 2 and set(local["status"]) == {"ok"}
    pd.testing.assert_frame_equal(_values(local), _values(dask), check_exact=False,
                                  rtol=1e-12)


class RaisingAllocator(JacobianTranspose):
    """Constructs fine (the sweep's checks pass), then fails when a worker runs it."""

    def __init__(self, effort_limit=None, solver=None) -> None:
        super().__init__(effort_limit)

    def reset(self, robot) -> None:
        raise RuntimeError("allocator broke at run time")


class ExitingAllocator(RaisingAllocator):
    """Kills the worker process that runs it, as a crashing C extension would."""

    def reset(self, robot) -> None:
        os._exit(1)


class SlowAllocator(RaisingAllocator):
    """The paper's J^T, after a pause: keeps its row in flight while the killer dies."""

    def reset(self, robot) -> None:
        time.sleep(2.0)


HERE = "tests.test_sweep_engines"


def test_bad_allocator_exits_2_before_any_case_runs(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('base = "paper-fig4"\ncontrollers = ["pd"]\n[set]\nduration = 0.5\n'
                    '[[axis]]\nkey = "controller.allocator"\nvalues = ["jt", "no_such_mod:A"]\n')
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "scenarios", "sweep", str(path), "--out",
                             str(out)], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert result.stderr.startswith("l1wbc: error: controller.allocator = 'no_such_mod:A': ")
    assert "in the sweep case {'controller.allocator': 'no_such_mod:A'}" in result.stderr
    assert not out.exists() and result.stdout == ""  # not even the "sweep ..." header


def test_failing_and_overrunning_cases_are_recorded_and_the_sweep_goes_on(tmp_path, capsys):
    path = tmp_path / "err.toml"
    path.write_text(f'base = "paper-fig4"\ncontrollers = ["pd", "pd@{HERE}:RaisingAllocator"]\n'
                    '[set]\nduration = 0.5\n'
                    '[[axis]]\nkey = "plant.object_mass"\nvalues = [2.5, 5.0]\n')
    code = main(["sweep", str(path), "--out", str(tmp_path / "err"), "--workers", "2",
                 "--no-progress"])
    assert code == 1 and "2 runs failed ({'error': 2})" in capsys.readouterr().err
    rows = read_results(tmp_path / "err")
    assert len(rows) == 4
    good, bad = rows[rows["controller"] == "pd"], rows[rows["controller"] != "pd"]
    assert set(good["status"]) == {"ok"} and set(good["error"]) == {""}
    assert set(bad["status"]) == {"error"}
    assert all("allocator broke at run time" in e for e in bad["error"])

    slow = tmp_path / "slow.toml"
    slow.write_text('base = "paper-fig4"\ncontrollers = ["pd"]\ntimeout_s = 0.2\n'
                    '[[axis]]\nkey = "duration"\nvalues = [0.05, 30.0]\n')
    code = main(["sweep", str(slow), "--out", str(tmp_path / "slow"), "--workers", "1",
                 "--no-progress"])
    assert code == 1 and "({'timeout': 1})" in capsys.readouterr().err
    rows = read_results(tmp_path / "slow").set_index("duration")
    assert rows.loc[0.05, "status"] == "ok"
    assert rows.loc[30.0, "status"] == "timeout" and "0.2 s" in rows.loc[30.0, "error"]
    assert rows.loc[30.0, "wall_time_s"] < 5.0


def test_a_row_that_kills_its_worker_is_the_only_one_blamed(tmp_path):
    # 5 rows on 2 workers (3 in flight). The killer goes first and dies at once, while the
    # next two rows are surely in flight (they pause 2 s): they are lost with the pool, but
    # must not be blamed.
    killer = f"pd@{HERE}:ExitingAllocator"
    slow = [f"{name}@{HERE}:SlowAllocator" for name in ("pd", "l1pd", "l1", "l1pd_ff")]
    raw = {"base": "paper-fig4", "controllers": [killer, *slow], "set": {"duration": 0.5}}
    summary = run_sweep(parse_sweep(raw), tmp_path, workers=2, progress=False)
    rows = read_results(tmp_path).set_index("controller")
    assert len(rows) == 5 and summary.computed == 5
    assert rows.loc[killer, "status"] == "error"
    assert "worker process died 2 times" in rows.loc[killer, "error"]
    innocent = rows.drop(index=killer)
    assert set(innocent["status"]) == {"ok"} and innocent["rms_error_mm"].notna().all()


def _parts(out: Path) -> int:
    return len(list((out / "parts").glob("part-*.parquet"))) if (out / "parts").is_dir() else 0


def _wait_for(condition, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out waiting for the sweep"
        time.sleep(0.05)


def test_killed_sweep_resumes_with_every_row_exactly_once(tmp_path):
    path = tmp_path / "kill.toml"
    path.write_text('name = "kill"\nbase = "paper-fig4"\ncontrollers = ["pd", "l1pd"]\n'
                    '[set]\nduration = 1.5\n[[axis]]\nkey = "plant.object_mass"\n'
                    'start = 2.5\nstop = 20.0\nnum = 10\n')
    out = tmp_path / "out"
    # per case, so that rows land one part at a time (a batch lands all its rows at once);
    # the resume below runs batched
    proc = subprocess.Popen([sys.executable, "-m", "scenarios", "sweep", str(path), "--out",
                             str(out), "--workers", "2", "--no-progress", "--per-case"],
                            cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        _wait_for(lambda: _parts(out) >= 2)
        parent = psutil.Process(proc.pid)
        workers = [p for p in parent.children(recursive=True)
                   if p.parent() and p.parent().pid != proc.pid]  # forkserver's children
        assert workers, "no worker processes found"
        workers[0].send_signal(signal.SIGKILL)
        landed = _parts(out)
        _wait_for(lambda: _parts(out) >= landed + 2)  # the parent survived the lost worker
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # anything of this sweep still alive
        except ProcessLookupError:
            pass
    partial = read_results(out)
    assert 0 < len(partial) < 20 and not (out / "results.parquet").exists()
    for part in (out / "parts").glob("part-*.parquet"):
        pq.read_table(part)  # every file under a final name is complete
    resumed = subprocess.run([sys.executable, "-m", "scenarios", "sweep", str(path), "--out",
                              str(out), "--workers", "2", "--resume", "--no-progress"],
                             cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(partial)} already done" in resumed.stdout
    raw = pq.read_table(out / "results.parquet").to_pandas()
    assert _parts(out) == 0 and len(raw) == 20
    assert not raw.duplicated(["case_id", "controller"]).any()
    manifest = read_manifest(out)
    expected = {(cid, c) for cid, _ in manifest["cases"] for c in manifest["controllers"]}
    assert set(zip(raw["case_id"], raw["controller"], strict=True)) == expected
    assert set(raw["status"]) == {"ok"} and raw["rms_error_mm"].notna().all()
    params = dict(manifest["cases"])
    for _, row in raw.iterrows():
        assert row["plant.object_mass"] == params[row["case_id"]]["plant.object_mass"]
    done = partial.merge(raw, on=["case_id", "controller"], suffixes=("", "_new"))
    assert (done["rms_error_mm"] == done["rms_error_mm_new"]).all()  # rows kept, not redone


def test_plots_mark_diverged_cases(tmp_path):
    raw = {"name": "plot", "base": "paper-fig4", "controllers": ["pd", "l1pd"],
           "set": {"duration": 1.0},
           "axis": [{"key": "faults.sensor_delay_steps", "values": [0, 60]},
                    {"key": "plant.object_mass", "values": [2.5, 5.0]}]}
    run_sweep(parse_sweep(raw), tmp_path, workers=2, progress=False)
    rows = read_results(tmp_path)
    assert "diverged" in set(rows.loc[rows["controller"] == "l1pd", "status"])
    heat = plot_sweep(tmp_path)
    curve = plot_sweep(tmp_path, "max_error_mm", x="faults.sensor_delay_steps",
                       path=tmp_path / "curve.png")
    assert heat.stat().st_size > 5_000 and curve.stat().st_size > 5_000

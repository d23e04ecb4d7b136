"""Running a sweep's rows: local processes (default) or an existing Dask cluster.

Both engines hand each (case, controller) to :func:`scenarios.sweep.worker.run_row` and
write every completed row at once (:class:`scenarios.sweep.store.PartWriter`), so an
interruption loses only what is in flight. Locally, a worker process that dies takes its
in-flight rows with it: the pool is rebuilt and those rows are rerun one at a time, so the
row that kills its worker is found without blaming the others; it is retried once, then
recorded as ``"error"``. On Dask, the scheduler reschedules work of a lost worker itself and a row
it gives up on (``KilledWorker``) is recorded as ``"error"``.

The local pool dies with the sweep however the sweep dies (:mod:`scenarios.sweep.lifeline`);
SIGTERM and SIGHUP stop it cleanly first: the pool is shut down, the rows written so far are
kept for ``--resume`` and the process exits with 128 + the signal number. One sweep at a
time may use an output folder (:func:`scenarios.sweep.store.lock`).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from scenarios.config import Scenario
from scenarios.schema import ScenarioError
from scenarios.sweep import lifeline, store
from scenarios.sweep.spec import Sweep
from scenarios.sweep.worker import CaseTimeout, column_value, run_batch, run_row

ENGINES = ("local", "dask")
CONNECT_TIMEOUT_S = 5.0
"""How long to wait for a Dask scheduler before giving up [s]."""
MAX_WORKER_DEATHS = 2
"""A row that killed this many worker processes (alone in flight) is recorded as an error."""
PRELOAD = ["scenarios.sweep._forkserver_guard", "scenarios.sweep.worker", "scenarios.runner",
           "scenarios.metrics"]
"""Modules the forkserver imports once; the guard first (it ties the forkserver's life to ours)."""
BATCH_CASES = 64
"""At most this many cases step in one batch (memory: about 3 MB per 10 s case)."""
MIN_BATCH_CASES = 8
"""Batches are not split below this size to give every worker one."""
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP")
                     if hasattr(signal, name))
"""Signals that stop a running sweep cleanly (the pool first), exit status 128 + signal."""


class SweepTerminated(SystemExit):
    """A stop signal (SIGTERM, SIGHUP) reached a running sweep; exits with 128 + its number."""

    def __init__(self, signum: int) -> None:
        super().__init__(128 + signum)
        self.signum = signum


@dataclass(frozen=True)
class Task:
    """One row to compute. timeout_s: its wall-clock limit [s]."""

    case_id: str
    params: dict[str, Any]
    scenario: Scenario
    controller: str
    timeout_s: float

    def run(self) -> dict[str, Any]:
        return run_row(self.case_id, self.params, self.scenario, self.controller,
                       self.timeout_s)

    def error_row(self, message: str) -> dict[str, Any]:
        params = {k: column_value(v) for k, v in self.params.items()}
        return {"case_id": self.case_id, "controller": self.controller, **params,
                "status": "error", "error": message, "wall_time_s": float("nan")}


@dataclass(frozen=True)
class BatchTask:
    """Rows of one controller on cases that step together (:mod:`scenarios.batch`).

    ``run`` returns their rows; if the batch fails (an exception, or it overruns the sum
    of its rows' time limits) its rows are run one by one instead, each with its own limit,
    so a failing case is charged to itself alone."""

    tasks: tuple[Task, ...]

    def run(self) -> list[dict[str, Any]]:
        first = self.tasks[0]
        try:
            return run_batch([(t.case_id, t.params, t.scenario) for t in self.tasks],
                             first.controller, sum(t.timeout_s for t in self.tasks))
        except (Exception, CaseTimeout):  # noqa: BLE001 - the per-case path decides
            return [task.run() for task in self.tasks]


@dataclass
class Summary:
    """What a run did: rows computed now, skipped (already done), counts by status, wall [s]."""

    computed: int = 0
    skipped: int = 0
    statuses: Counter = field(default_factory=Counter)
    wall_s: float = 0.0

    @property
    def rows_per_s(self) -> float:
        return self.computed / self.wall_s if self.wall_s > 0 else 0.0


def pending_tasks(sweep: Sweep, done: set[tuple[str, str]]) -> list[Task]:
    """The rows of ``sweep`` not in ``done``, in case order."""
    return [Task(c.case_id, c.params, c.scenario, name, sweep.timeout_s)
            for c in sweep.cases for name in sweep.controllers
            if (c.case_id, name) not in done]


def plan(tasks: list[Task], workers: int) -> list[Task | BatchTask]:
    """Group the rows that can step together (:func:`scenarios.batch.batch_key`) into
    batches of at most ``BATCH_CASES``, split so that ``workers`` processes all get one
    when there are enough rows; the others stay single rows (QP allocators, URDF robots)."""
    from scenarios.batch import batch_key, batch_reason

    groups: dict[tuple, list[Task]] = {}
    single: list[Task | BatchTask] = []
    for task in tasks:
        if batch_reason(task.scenario, task.controller):
            single.append(task)
        else:
            groups.setdefault(batch_key(task.scenario, task.controller), []).append(task)
    batchable = sum(len(g) for g in groups.values())
    size = min(BATCH_CASES, max(MIN_BATCH_CASES, -(-batchable // max(workers, 1))))
    units: list[Task | BatchTask] = []
    for group in groups.values():
        for start in range(0, len(group), size):
            chunk = group[start:start + size]
            units.append(BatchTask(tuple(chunk)) if len(chunk) > 1 else chunk[0])
    return units + single


def _rows_of(unit: Task | BatchTask) -> list[Task]:
    return list(unit.tasks) if isinstance(unit, BatchTask) else [unit]


def run_sweep(sweep: Sweep, out: Path, *, engine: str = "local", workers: int | None = None,
              scheduler: str | None = None, resume: bool = False,
              progress: bool | None = None, batch: bool = True,
              announce: Callable[[], None] | None = None) -> Summary:
    """Run the rows of ``sweep`` missing from ``out`` and compact the results.

    ``batch``: step the rows that allow it together (:func:`plan`); False runs every row
    on its own (the reference path; the rows are the same to rounding). ``announce`` is
    called once every option and ``out`` have been checked (the engine, the workers, the
    scheduler, the folder's lock and its earlier results), just before the first row
    runs: a caller prints its header there, so bad input prints nothing else."""
    if engine not in ENGINES:
        raise ScenarioError("--engine", engine, f"must be one of {ENGINES}")
    if workers is not None and workers < 1:
        raise ScenarioError("--workers", workers, "must be at least 1")
    client = _connect(scheduler) if engine == "dask" else None
    try:
        with store.lock(Path(out)):
            return _run_locked(sweep, Path(out), client, workers, resume, progress, batch,
                               announce)
    finally:
        if client is not None:
            client.close()


def _run_locked(sweep: Sweep, out: Path, client, workers: int | None, resume: bool,
                progress: bool | None, batch: bool,
                announce: Callable[[], None] | None = None) -> Summary:
    """:func:`run_sweep` once ``out`` is locked."""
    done = store.prepare(out, sweep, resume)
    if announce is not None:
        announce()
    tasks = pending_tasks(sweep, done)
    workers = workers or os.cpu_count() or 1
    units = plan(tasks, workers if client is None else _cluster_size(client)) if batch \
        else list(tasks)
    summary = Summary(skipped=len(done))
    writer = store.PartWriter(out, sweep.digest)
    bar = tqdm(total=len(tasks) + len(done), initial=len(done), unit="run", desc=sweep.name,
               disable=not (sys.stderr.isatty() if progress is None else progress),
               dynamic_ncols=True, smoothing=0.1)
    start = time.perf_counter()

    def record(rows: list[dict[str, Any]]) -> None:
        writer.write(rows)
        for row in rows:
            summary.statuses[row["status"]] += 1
        summary.computed += len(rows)
        bar.update(len(rows))
        bar.set_postfix({k: v for k, v in sorted(summary.statuses.items())}, refresh=False)

    try:
        with _stop_signals_raise():
            if client is None:
                _run_local(units, workers, record, str(out / store.WORKER_LOG))
            else:
                _run_dask(client, units, record)
    except SweepTerminated as exc:
        bar.close()
        print(f"l1wbc: {signal.Signals(exc.signum).name}: sweep stopped; the "
              f"{summary.computed + summary.skipped} runs done are kept in {out}/ (run again "
              "with --resume to complete it)", file=sys.stderr, flush=True)
        raise
    finally:
        bar.close()
        summary.wall_s = time.perf_counter() - start
        log = out / store.WORKER_LOG
        if log.is_file() and log.stat().st_size == 0:
            log.unlink()  # nothing to read: no clutter
    store.compact(out, sweep.digest)
    return summary


@contextlib.contextmanager
def _stop_signals_raise() -> Iterator[None]:
    """Turn SIGTERM/SIGHUP into :class:`SweepTerminated` while the block runs (main thread).

    The first such signal raises (so that ``finally`` blocks stop the pool); the default
    action is back in place for a second one.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_DFL)
        raise SweepTerminated(signum)

    previous = {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, action in previous.items():
            signal.signal(sig, action)


# --- local processes -------------------------------------------------------------------


def _pool(workers: int, log_path: str | None = None) -> ProcessPoolExecutor:
    """A pool whose workers die with this process and write their output to ``log_path``."""
    if "forkserver" in mp.get_all_start_methods():
        context = mp.get_context("forkserver")
        context.set_forkserver_preload(PRELOAD)
        from multiprocessing import forkserver, util

        with lifeline.forkserver_environment():
            forkserver.ensure_running()  # now, from this thread (see forkserver_environment)
        temp_dir = util.get_temp_dir()  # where the forkserver's socket is (pymp-*)
    else:
        context, temp_dir = mp.get_context("spawn"), None
    return ProcessPoolExecutor(workers, mp_context=context, initializer=lifeline.worker_init,
                               initargs=(os.getpid(), log_path, temp_dir))


def _run_local(tasks: list[Task | BatchTask], workers: int,
               record: Callable[[list[dict[str, Any]]], None],
               log_path: str | None = None) -> None:
    """Run ``tasks`` on ``workers`` processes, at most ``workers + 1`` in flight.

    A worker that dies breaks the whole pool and every row in flight is lost with it,
    but only one of them killed it. So no death is charged then: the lost rows become
    suspects, run one at a time on a fresh pool until each has finished or one dies alone
    in flight, which is the culprit and the only row charged a death. A culprit charged
    MAX_WORKER_DEATHS deaths becomes an ``"error"`` row and the remaining suspects return
    to the parallel queue (any of them may still be a culprit: it is isolated again). A
    batch lost with a pool is split into its rows, which become suspects.
    """
    pending: deque[Task | BatchTask] = deque(tasks)
    suspects: deque[Task] = deque()  # lost with a broken pool; run alone
    deaths: Counter = Counter()
    pool = _pool(workers, log_path)
    in_flight: dict[Future, Task | BatchTask] = {}
    try:
        while pending or suspects or in_flight:
            if suspects:
                if not in_flight:
                    task = suspects.popleft()
                    in_flight[pool.submit(task.run)] = task
            else:
                while pending and len(in_flight) < workers + 1:
                    task = pending.popleft()
                    in_flight[pool.submit(task.run)] = task
            finished, _ = wait(in_flight, timeout=1.0, return_when=FIRST_COMPLETED)
            rows, lost = [], []
            for future in finished:
                unit = in_flight.pop(future)
                try:
                    result = future.result()
                    rows.extend(result if isinstance(unit, BatchTask) else [result])
                except BrokenProcessPool:
                    lost.extend(_rows_of(unit))
                except Exception as exc:  # noqa: BLE001 - e.g. an unpicklable result
                    rows.extend(t.error_row(f"{type(exc).__name__}: {exc}")
                                for t in _rows_of(unit))
            if lost:  # a worker died: every row in flight is gone with the pool
                for unit in in_flight.values():
                    lost.extend(_rows_of(unit))
                in_flight.clear()
                _stop(pool)
                pool = _pool(workers, log_path)
                if len(lost) > 1:  # any of them may have killed it: isolate, charge none
                    suspects.extend(lost)
                else:  # alone in flight: this row killed the worker
                    task = lost[0]
                    key = (task.case_id, task.controller)
                    deaths[key] += 1
                    if deaths[key] >= MAX_WORKER_DEATHS:
                        rows.append(task.error_row(f"worker process died {deaths[key]} "
                                                   "times while running this case"))
                        pending.extendleft(reversed(suspects))  # their turn, in order
                        suspects.clear()
                    else:
                        suspects.appendleft(task)  # retry it alone, straight away
            record(rows)
    finally:
        _stop(pool)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Shut ``pool`` down now, terminating workers that still run a case."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5.0)


# --- Dask ------------------------------------------------------------------------------


def _connect(address: str | None):
    """A ``dask.distributed.Client`` for ``address``, or one clear ScenarioError."""
    if not address:
        raise ScenarioError("--scheduler", address, "is required with --engine dask "
                            "(e.g. tcp://host:8786)")
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise ScenarioError("--engine", "dask", f"needs dask[distributed] ({exc})") from None
    try:
        return Client(address, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError by address
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ScenarioError("--scheduler", address, f"cannot be reached within "
                            f"{CONNECT_TIMEOUT_S:g} s ({reason})") from None


def _cluster_size(client) -> int:
    """Worker threads of the cluster (at least 1)."""
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # noqa: BLE001 - a scheduler that does not say
        return 1


def _run_dask(client, tasks: list[Task | BatchTask], record) -> None:
    from dask.distributed import as_completed

    futures = {}
    for unit in tasks:
        first = _rows_of(unit)[0]
        key = (f"l1wbc-{first.case_id}-{first.controller}-{len(_rows_of(unit))}-"
               f"{os.getpid()}-{time.time_ns()}")
        futures[client.submit(type(unit).run, unit, key=key)] = unit
    try:
        for future in as_completed(futures, loop=client.loop):
            unit = futures[future]
            try:
                result = future.result()
                rows = result if isinstance(unit, BatchTask) else [result]
            except Exception as exc:  # noqa: BLE001 - KilledWorker, lost data, ...
                rows = [t.error_row(f"{type(exc).__name__}: {exc}") for t in _rows_of(unit)]
            record(rows)
    finally:
        client.cancel(list(futures))

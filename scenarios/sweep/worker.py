"""One case x controller -> one flat result row (what runs on a worker).

A row holds the case id, the controller, the parameter values (one column per axis key),
every scalar metric of :func:`scenarios.metrics.compute_metrics` with lists flattened into
``_x``/``_z`` (per task axis) or ``_0``/``_1`` (per actuator, per statistic) columns, the
status (``"ok"``, ``"diverged"``, ``"error"``, ``"timeout"``), the error text and the wall
time. A case that raises or overruns its time limit becomes a row, never an exception.

The time limit is enforced inside the worker: with SIGALRM in a process's main thread
(local engine), else by raising :class:`CaseTimeout` asynchronously in the worker thread
(Dask). Both interrupt the simulation's Python loop; a call stuck inside C code is
interrupted when it returns.
"""

from __future__ import annotations

import ctypes
import json
import math
import numbers
import signal
import threading
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from scenarios.config import Scenario

TASK_AXIS_NAMES = ("x", "z")
"""Suffixes of per-task-axis metrics (``ss_error_mm``)."""
PER_AXIS_METRICS = ("ss_error_mm",)
SKIPPED_METRICS = ("status", "message")
STATUSES = ("ok", "diverged", "error", "timeout")


class CaseTimeout(BaseException):  # noqa: N818 - reads better at the raise site
    """A case ran longer than its time limit.

    A BaseException, like KeyboardInterrupt: it is raised asynchronously inside whatever
    the case is running, and the ``except Exception`` of a controller, an allocator's
    fallback or the runner's plug-in guard must not take it for their own failure."""


def run_row(case_id: str, params: dict[str, Any], scenario: Scenario, controller: str,
            timeout_s: float) -> dict[str, Any]:
    """Simulate ``controller`` on ``scenario`` and return its result row."""
    from scenarios.metrics import compute_metrics
    from scenarios.runner import simulate

    row = _row_head(case_id, params, controller)
    start = time.perf_counter()
    try:
        with time_limit(timeout_s):
            log = simulate(scenario, controller)
            metrics = compute_metrics(log)
        row.update(flatten_metrics(metrics))
        row["status"], row["error"] = log.status, log.message
    except CaseTimeout:
        row["status"] = "timeout"
        row["error"] = f"{controller} exceeded the {timeout_s:g} s time limit"
    except Exception as exc:  # noqa: BLE001 - a failing case is a result, not a crash
        row["status"] = "error"
        last = traceback.extract_tb(exc.__traceback__)[-1]
        row["error"] = (f"{type(exc).__name__}: {exc} (at {last.filename.split('/')[-1]}:"
                        f"{last.lineno})")
    row["wall_time_s"] = time.perf_counter() - start
    return row


def run_batch(rows: list[tuple[str, dict[str, Any], Scenario]], controller: str,
               timeout_s: float) -> list[dict[str, Any]]:
    """Rows of ``controller`` on many cases stepped together (:mod:`scenarios.batch`): the
    same columns as :func:`run_row` from the same metrics; each row's ``wall_time_s`` is
    its share of the batch's. Raises :class:`CaseTimeout` past ``timeout_s`` (for the whole
    batch) and whatever the batch raises: the caller then runs the cases one by one."""
    from scenarios.batch import simulate_batch
    from scenarios.metrics import compute_metrics

    start = time.perf_counter()
    with time_limit(timeout_s):
        logs = simulate_batch([scenario for _, _, scenario in rows], controller)
        out = []
        for (case_id, params, _), log in zip(rows, logs, strict=True):
            row = _row_head(case_id, params, controller)
            row.update(flatten_metrics(compute_metrics(log)))
            row["status"], row["error"] = log.status, log.message
            out.append(row)
    share = (time.perf_counter() - start) / max(len(out), 1)
    for row in out:
        row["wall_time_s"] = share
    return out


def _row_head(case_id: str, params: dict[str, Any], controller: str) -> dict[str, Any]:
    row: dict[str, Any] = {"case_id": case_id, "controller": controller}
    row.update({key: column_value(v) for key, v in params.items()})
    return row


def column_value(value: Any) -> Any:
    """A parameter as a Parquet scalar: lists become their JSON text."""
    return json.dumps(value) if isinstance(value, list) else value


def flatten_metrics(metrics: dict[str, Any]) -> dict[str, float]:
    """Scalar metrics as floats (None -> NaN); lists become ``_x``/``_z`` or ``_i`` columns.

    Metrics that are not numbers (e.g. the task ``axes`` names) are not columns.
    """
    out: dict[str, float] = {}
    for name, value in metrics.items():
        if name in SKIPPED_METRICS or not _numeric(value):
            continue
        if isinstance(value, list | tuple):
            suffixes = TASK_AXIS_NAMES if name in PER_AXIS_METRICS and len(value) == 2 \
                else [str(i) for i in range(len(value))]
            for suffix, item in zip(suffixes, value, strict=True):
                out[f"{name}_{suffix}"] = _float(item)
        else:
            out[name] = _float(value)
    return out


def _numeric(value: Any) -> bool:
    """True for a number, None, or a list/tuple of those."""
    items = value if isinstance(value, list | tuple) else [value]
    return all(v is None or isinstance(v, numbers.Real) for v in items)


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


@contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`CaseTimeout` in this thread after ``seconds`` of wall time."""
    if threading.current_thread() is threading.main_thread():
        def on_alarm(signum: int, frame: Any) -> None:
            raise CaseTimeout

        previous = signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, seconds)
        try:
            yield
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, previous)
        return
    thread_id = threading.get_ident()
    done, lock = threading.Event(), threading.Lock()

    def interrupt() -> None:
        with lock:  # never fire once the block has left (the lock orders the two)
            if not done.is_set():
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread_id),
                                                           ctypes.py_object(CaseTimeout))

    timer = threading.Timer(seconds, interrupt)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        with lock:
            done.set()
        timer.cancel()

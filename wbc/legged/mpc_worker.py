"""The force MPC solved off the tick: in a worker process, or inline, with the same numbers.

A :class:`ForcePlanner <wbc.legged.force_plan.ForcePlanner>` hands each replan to a
:class:`PlanSolver`: ``submit`` the problem at tick k, ``collect`` the plan at tick
k + L (``gait.mpc.latency``). Two implementations give the same plans for the same
sequence of problems, because each owns one persistent :class:`~wbc.legged.mpc.ConvexMPC`
and solves the problems in order (its warm start is the previous plan of that planner):

* :class:`InlineSolver` solves at ``submit``, in the calling thread;
* :class:`WorkerSolver` sends the problem to a worker process and ``collect`` blocks until
  its plan is back. Problem and plan cross the pipe as one flat message each
  (:mod:`wbc.legged.plan_wire`); the solve runs on another core while the ticks go on.

One worker process serves every planner of the interpreter (a planner has a key in it);
it is started at the first :class:`WorkerSolver` (:func:`main`, in a new interpreter
with one BLAS thread), reads its requests from a pipe, and exits when that pipe closes: at
the interpreter's exit, or when the parent dies, however it dies. It opens no socket and
writes no file. :func:`make_plan_solver` picks inline where a worker would only compete
for cores: in a process that multiprocessing started (a sweep's worker runs one case per
core) and where the platform cannot pass pipes to a child.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import subprocess
import sys
import threading
import weakref
from multiprocessing.connection import Connection
from typing import Any, Protocol

import numpy as np

import wbc.legged.plan_wire as plan_wire
from wbc.legged.mpc import ConvexMPC, MPCPlan, MPCSettings

PlanArguments = tuple[Any, ...]
"""The positional arguments of :meth:`ConvexMPC.plan <wbc.legged.mpc.ConvexMPC.plan>`."""
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Set to 1 in the worker's environment: its 120 x 120 products gain nothing from a
second thread and would take the core the tick runs on."""


class PlanSolver(Protocol):
    """Solves a planner's MPC problems in the order they are submitted."""

    def submit(self, arguments: PlanArguments) -> None:
        """Start solving one problem (at most one is outstanding)."""

    def collect(self) -> MPCPlan:
        """The plan of the outstanding problem (blocks until it is solved)."""

    def close(self) -> None:
        """Release the solver's resources (idempotent)."""


class InlineSolver:
    """Solves at :meth:`submit`, in the calling thread (see the module docstring)."""

    def __init__(self, settings: MPCSettings, feet: int, pyramid: np.ndarray,
                 stance_bounds: tuple[np.ndarray, np.ndarray]) -> None:
        self.mpc = ConvexMPC(settings, feet, pyramid, stance_bounds)
        self._plan: MPCPlan | None = None

    def submit(self, arguments: PlanArguments) -> None:
        self._plan = self.mpc.plan(*arguments)

    def collect(self) -> MPCPlan:
        plan, self._plan = self._plan, None
        if plan is None:
            raise RuntimeError("collect() without a submitted problem")
        return plan

    def close(self) -> None:
        self._plan = None


class WorkerSolver:
    """Solves in the interpreter's MPC worker process (see the module docstring)."""

    def __init__(self, settings: MPCSettings, feet: int, pyramid: np.ndarray,
                 stance_bounds: tuple[np.ndarray, np.ndarray]) -> None:
        self._worker = _worker()
        self._key = self._worker.open((settings, feet, np.asarray(pyramid, float),
                                       tuple(np.asarray(b, float) for b in stance_bounds)))
        self._sequence = itertools.count()
        self._outstanding: int | None = None
        self._finalizer = weakref.finalize(self, self._worker.drop, self._key)

    def submit(self, arguments: PlanArguments) -> None:
        if self._outstanding is not None:
            raise RuntimeError("submit() while a plan is outstanding")
        sequence = next(self._sequence)
        self._worker.submit(self._key, sequence, arguments)  # (raises if the worker ended)
        self._outstanding = sequence

    def collect(self) -> MPCPlan:
        if self._outstanding is None:
            raise RuntimeError("collect() without a submitted problem")
        sequence, self._outstanding = self._outstanding, None
        return self._worker.collect(self._key, sequence)

    def close(self) -> None:
        self._finalizer()


def make_plan_solver(settings: MPCSettings, feet: int, pyramid: np.ndarray,
                     stance_bounds: tuple[np.ndarray, np.ndarray]) -> PlanSolver:
    """A :class:`WorkerSolver` when ``settings.worker`` and a worker helps, else an
    :class:`InlineSolver` (see the module docstring); both give the same plans."""
    inline = (not settings.worker or multiprocessing.parent_process() is not None
              or os.name != "posix")
    kind = InlineSolver if inline else WorkerSolver
    return kind(settings, feet, pyramid, stance_bounds)


class WorkerError(RuntimeError):
    """The MPC worker process ended or could not solve (its message says which)."""


class _Worker:
    """The parent's end of the worker process; thread-safe."""

    def __init__(self) -> None:
        request_read, request_write = os.pipe()
        reply_read, reply_write = os.pipe()
        env = {**os.environ, **dict.fromkeys(BLAS_THREAD_VARIABLES, "1")}
        self.process = subprocess.Popen(
            [sys.executable, "-c", "from wbc.legged.mpc_worker import main; main()",
             str(request_read), str(reply_write)], pass_fds=(request_read, reply_write),
            stdin=subprocess.DEVNULL, env=env)
        os.close(request_read)
        os.close(reply_write)
        self._requests = Connection(request_write, readable=False)
        self._replies = Connection(reply_read, writable=False)
        self._lock = threading.Lock()
        self._keys = itertools.count()
        self._arrived: dict[tuple[int, int], MPCPlan | str] = {}

    def _send(self, message: bytes) -> None:
        try:
            self._requests.send_bytes(message)
        except OSError as exc:
            raise WorkerError(f"the MPC worker process (pid {self.process.pid}) has ended "
                              f"({exc}); its plans are lost") from None

    def open(self, arguments: tuple) -> int:
        with self._lock:
            key = next(self._keys)
            self._send(plan_wire.pack_control(("open", key, arguments)))
            return key

    def submit(self, key: int, sequence: int, arguments: PlanArguments) -> None:
        with self._lock:
            self._send(plan_wire.pack_problem(key, sequence, arguments))

    def collect(self, key: int, sequence: int) -> MPCPlan:
        with self._lock:
            while (key, sequence) not in self._arrived:
                try:
                    got_key, got_sequence, plan = plan_wire.unpack_plan(
                        self._replies.recv_bytes())
                except (EOFError, OSError):
                    raise WorkerError(f"the MPC worker process (pid {self.process.pid}) "
                                      f"has ended (exit code {self.process.poll()}); its "
                                      "plans are lost") from None
                self._arrived[(got_key, got_sequence)] = plan
            plan = self._arrived.pop((key, sequence))
        if isinstance(plan, str):
            raise WorkerError(f"the MPC worker could not solve: {plan}")
        return plan

    def drop(self, key: int) -> None:
        with self._lock:
            if self.process.poll() is None:
                try:
                    self._requests.send_bytes(plan_wire.pack_control(("close", key)))
                except OSError:
                    pass
            for pending in [k for k in self._arrived if k[0] == key]:
                del self._arrived[pending]

    def close(self) -> None:
        """Close the request pipe (the worker exits) and reap the process."""
        self._requests.close()
        try:
            self.process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self._replies.close()


_WORKER: _Worker | None = None
_WORKER_LOCK = threading.Lock()


def _worker() -> _Worker:
    """The interpreter's worker, started at the first call (or again after it ended)."""
    global _WORKER
    with _WORKER_LOCK:
        if _WORKER is None or _WORKER.process.poll() is not None:
            _WORKER = _Worker()
            weakref.finalize(_WORKER, _Worker.close, _WORKER)  # also at the interpreter's exit
        return _WORKER


def serve(requests: Connection, replies: Connection) -> None:
    """The worker's loop: one :class:`ConvexMPC` per key, problems solved in order; returns
    when the request pipe closes."""
    planners: dict[int, ConvexMPC] = {}
    while True:
        try:
            message = requests.recv_bytes()
        except (EOFError, OSError):
            return
        if plan_wire.kind(message) == plan_wire.CONTROL:
            control = plan_wire.unpack_control(message)
            if control[0] == "open":
                planners[control[1]] = ConvexMPC(*control[2])
            else:
                planners.pop(control[1], None)
            continue
        key, sequence = plan_wire.address(message)
        try:
            _, _, arguments = plan_wire.unpack_problem(message)
            reply: MPCPlan | str = planners[key].plan(*arguments)
        except Exception as exc:  # sent back: the tick that collects it raises
            reply = f"{type(exc).__name__}: {exc}"
        try:
            replies.send_bytes(plan_wire.pack_plan(key, sequence, reply))
        except OSError:
            return


def main() -> None:
    """The worker process's entry: ``sys.argv[1:]`` are the request pipe's read end and
    the reply pipe's write end (file descriptors)."""
    serve(Connection(int(sys.argv[1]), writable=False),
          Connection(int(sys.argv[2]), readable=False))

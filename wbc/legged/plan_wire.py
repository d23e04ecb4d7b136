"""The force MPC's problems and plans as flat float64 messages (the worker's pipe format).

A replan crosses the pipe to :mod:`wbc.legged.mpc_worker` twice: the problem (the
arguments of :meth:`ConvexMPC.plan <wbc.legged.mpc.ConvexMPC.plan>`) out, the
:class:`~wbc.legged.mpc.MPCPlan` back. Pickled, the two cost the tick 120-200 us inside a
walking run (the pickler's generic machinery over a dozen small arrays; 30 us timed
alone), on the ticks that make the walking tick's p90 and p99. Here each is one header of
int64s and one float64 payload, written and read with a handful of numpy calls; the
numbers cross bit for bit (float64 copies; the stance flags as 0.0 / 1.0).

Message layout: ``int64[8]`` header ``(kind, key, sequence, a, b, c, d, e)`` then float64
words. ``kind`` is :data:`PROBLEM`, :data:`PLAN`, :data:`ERROR` (a worker's exception, its
text in UTF-8 after the header) or :data:`CONTROL` (a planner opened or closed: rare, so
pickled after the header).
"""

from __future__ import annotations

import pickle

import numpy as np

from wbc.legged.mpc import MPCPlan

CONTROL, PROBLEM, PLAN, ERROR = 0, 1, 2, 3
"""Message kinds."""
_HEADER = 8
_STATE = 12


def _header(message_kind: int, key: int = 0, sequence: int = 0, *fields: int) -> bytes:
    """The ``int64[8]`` header, the fields after (kind, key, sequence) padded with 0."""
    values = [message_kind, key, sequence, *fields]
    return np.array(values + [0] * (_HEADER - len(values)), dtype=np.int64).tobytes()


def kind(message: bytes) -> int:
    """The kind of a message."""
    return int(np.frombuffer(message, np.int64, 1)[0])


def address(message: bytes) -> tuple[int, int]:
    """(key, sequence) of a problem or plan message."""
    _, key, sequence = np.frombuffer(message, np.int64, 3).tolist()
    return key, sequence


def pack_control(message: tuple) -> bytes:
    """``("open", key, arguments)`` or ``("close", key)`` as one message."""
    return _header(CONTROL) + pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)


def unpack_control(message: bytes) -> tuple:
    """The tuple of a :func:`pack_control` message."""
    return pickle.loads(message[8 * _HEADER:])


def pack_problem(key: int, sequence: int, arguments: tuple) -> bytes:
    """``(x0 (12,), reference (N, 12), feet (N, nf, 3), stance (N, nf), mass, inertia
    (3, 3), wrench (6,) | None, heading, frames (N, nf, 3, 3) | None, caps (N, nf) |
    None)`` as one message."""
    x0, reference, feet, stance, mass, inertia, wrench, heading, frames, caps = arguments
    n, nf = np.shape(stance)
    shapes = {"x0": (x0, (_STATE,)), "reference": (reference, (n, _STATE)),
              "feet": (feet, (n, nf, 3)), "inertia": (inertia, (3, 3)),
              "wrench": (wrench, (6,)), "frames": (frames, (n, nf, 3, 3)),
              "caps": (caps, (n, nf))}
    for name, (value, shape) in shapes.items():
        if value is not None and np.shape(value) != shape:
            raise ValueError(f"MPC problem: {name} has shape {np.shape(value)}, {shape} "
                             f"expected for stance {(n, nf)}")
    flags = (wrench is not None) | (frames is not None) << 1 | (caps is not None) << 2
    parts = [np.ravel(x0), np.ravel(reference), np.ravel(feet), np.ravel(stance),
             np.array([mass, heading]), np.ravel(inertia)]
    parts += [np.ravel(a) for a in (wrench, frames, caps) if a is not None]
    return _header(PROBLEM, key, sequence, n, nf, flags) \
        + np.concatenate(parts).astype(float, copy=False).tobytes()


def unpack_problem(message: bytes) -> tuple[int, int, tuple]:
    """(key, sequence, the arguments) of a :func:`pack_problem` message."""
    _, key, sequence, n, nf, flags, _, _ = np.frombuffer(message, np.int64, _HEADER).tolist()
    words = np.frombuffer(message, float, offset=8 * _HEADER)
    expected = _STATE * (1 + n) + n * nf * 4 + 11 + 6 * (flags & 1) \
        + n * nf * 9 * (flags >> 1 & 1) + n * nf * (flags >> 2 & 1)
    if words.size != expected:
        raise ValueError(f"MPC problem message of {words.size} words, {expected} expected")
    at = 0

    def take(*shape: int) -> np.ndarray:
        nonlocal at
        size = int(np.prod(shape))
        out = words[at:at + size].reshape(shape).copy()
        at += size
        return out

    x0, reference, feet = take(_STATE), take(n, _STATE), take(n, nf, 3)
    stance = take(n, nf) != 0.0
    mass, heading = take(2).tolist()
    inertia = take(3, 3)
    wrench = take(6) if flags & 1 else None
    frames = take(n, nf, 3, 3) if flags & 2 else None
    caps = take(n, nf) if flags & 4 else None
    return key, sequence, (x0, reference, feet, stance, mass, inertia, wrench, heading,
                           frames, caps)


def pack_plan(key: int, sequence: int, plan: MPCPlan | str) -> bytes:
    """A plan, or a worker's error text, as one message."""
    if isinstance(plan, str):
        return _header(ERROR, key, sequence) + plan.encode()
    n, nf = plan.stance.shape
    status = plan.status.encode()
    header = _header(PLAN, key, sequence, n, nf, int(plan.success), plan.iterations,
                     len(status))
    words = np.concatenate([[plan.solve_time_s], np.ravel(plan.forces),
                            np.ravel(plan.stance), np.ravel(plan.states)])
    return header + words.astype(float, copy=False).tobytes() + status


def unpack_plan(message: bytes) -> tuple[int, int, MPCPlan | str]:
    """(key, sequence, the plan or the worker's error text) of a :func:`pack_plan`
    message."""
    message_kind, key, sequence, n, nf, success, iterations, length = np.frombuffer(
        message, np.int64, _HEADER).tolist()
    if message_kind == ERROR:
        return key, sequence, bytes(message[8 * _HEADER:]).decode()
    size = 1 + n * nf * 3 + n * nf + n * _STATE
    if message_kind != PLAN or len(message) != 8 * (_HEADER + size) + length:
        raise ValueError(f"MPC plan message of kind {message_kind} and {len(message)} bytes, "
                         f"{8 * (_HEADER + size) + length} expected")
    words = np.frombuffer(message, float, size, offset=8 * _HEADER)
    forces = words[1:1 + n * nf * 3].reshape(n, nf, 3).copy()
    stance = words[1 + n * nf * 3:1 + n * nf * 4].reshape(n, nf) != 0.0
    states = words[1 + n * nf * 4:].reshape(n, _STATE).copy()
    status = bytes(message[8 * (_HEADER + size):8 * (_HEADER + size) + length]).decode()
    return key, sequence, MPCPlan(forces, stance, states, bool(success), status, iterations,
                                  float(words[0]))

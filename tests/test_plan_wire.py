"""The force MPC's pipe format (wbc.legged.plan_wire): problems and plans cross bit for
bit, with and without their optional parts; malformed ones are refused. (That the worker's
plans are those solved inline: tests/test_mpc_latency.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from wbc.legged import plan_wire
from wbc.legged.mpc import MPCPlan


def _problem(rng: np.random.Generator, n: int, nf: int, wrench: bool, frames: bool,
             caps: bool) -> tuple:
    return (rng.normal(size=12), rng.normal(size=(n, 12)), rng.normal(size=(n, nf, 3)),
            rng.random((n, nf)) < 0.5, float(rng.uniform(10, 90)),
            rng.normal(size=(3, 3)), rng.normal(size=6) if wrench else None,
            float(rng.normal()), rng.normal(size=(n, nf, 3, 3)) if frames else None,
            rng.uniform(0, 600, size=(n, nf)) if caps else None)


@pytest.mark.parametrize("wrench", [False, True])
@pytest.mark.parametrize("frames", [False, True])
@pytest.mark.parametrize("caps", [False, True])
@pytest.mark.parametrize("n, nf", [(10, 4), (3, 2)])
def test_a_problem_crosses_bit_for_bit(wrench, frames, caps, n, nf):
    sent = _problem(np.random.default_rng(n + 2 * wrench + 4 * frames + 8 * caps), n, nf,
                    wrench, frames, caps)
    message = plan_wire.pack_problem(7, 123, sent)
    assert plan_wire.kind(message) == plan_wire.PROBLEM
    key, sequence, got = plan_wire.unpack_problem(message)
    assert (key, sequence) == (7, 123) and len(got) == len(sent)
    for a, b in zip(sent, got, strict=True):
        if a is None:
            assert b is None
        elif isinstance(a, float):
            assert isinstance(b, float) and a == b
        else:
            assert b.dtype == np.asarray(a).dtype and b.shape == np.shape(a)
            assert np.array_equal(a, b) and b.flags.writeable


def test_a_truncated_problem_is_refused():
    message = plan_wire.pack_problem(0, 0, _problem(np.random.default_rng(0), 10, 4, True,
                                                    False, True))
    with pytest.raises(ValueError, match="words"):
        plan_wire.unpack_problem(message[:-8])


@pytest.mark.parametrize("success, status", [(True, "PROXQP_SOLVED"),
                                             (False, "PROXQP_MAX_ITER_REACHED")])
def test_a_plan_crosses_bit_for_bit(success, status):
    rng = np.random.default_rng(3)
    sent = MPCPlan(rng.normal(size=(10, 4, 3)), rng.random((10, 4)) < 0.5,
                   rng.normal(size=(10, 12)), success, status, 17, 1.234e-3)
    key, sequence, got = plan_wire.unpack_plan(plan_wire.pack_plan(2, 9, sent))
    assert (key, sequence) == (2, 9)
    assert (got.success, got.status, got.iterations, got.solve_time_s) == \
        (success, status, 17, 1.234e-3)
    for name in ("forces", "stance", "states"):
        a, b = getattr(sent, name), getattr(got, name)
        assert b.dtype == a.dtype and np.array_equal(a, b)


def test_a_misshapen_problem_is_refused_before_it_is_sent():
    args = list(_problem(np.random.default_rng(1), 10, 4, False, False, False))
    args[1] = np.zeros((11, 12))  # the reference one step too long
    with pytest.raises(ValueError, match="reference has shape"):
        plan_wire.pack_problem(0, 0, tuple(args))


def test_a_worker_error_crosses_as_its_text():
    text = "LinAlgError: Singular matrix (é)"
    assert plan_wire.unpack_plan(plan_wire.pack_plan(1, 2, text)) == (1, 2, text)


def test_control_messages_round_trip():
    message = ("open", 4, ("settings", 4, np.eye(3)))
    got = plan_wire.unpack_control(plan_wire.pack_control(message))
    assert plan_wire.kind(plan_wire.pack_control(message)) == plan_wire.CONTROL
    assert got[:2] == message[:2] and np.array_equal(got[2][2], np.eye(3))

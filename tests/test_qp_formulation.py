"""QPFormulation: stacking is exact, buffers are reused, bad terms are named."""

from __future__ import annotations

import numpy as np
import pytest

from robots.planar_arm import planar_arm
from tests.qp_helpers import state
from wbc.qp import QPFormulation, TickContext, VariableLayout
from wbc.qp.terms import BlockTargetTask, EffortBound


class ConstantTask:
    def __init__(self, a: np.ndarray, b: np.ndarray, weight) -> None:
        self.name, self.dim, self.weight = "constant", a.shape[0], weight
        self.a, self.b = a, b

    def residual(self, ctx):
        return self.a, self.b


def context() -> TickContext:
    robot = planar_arm()
    _, _, kin = state(robot, 30.0)
    return TickContext(robot=robot, kin=kin, force=np.zeros(2),
                       extras={"target": np.array([1.0, -2.0, 0.5])})


def test_objective_is_the_sum_of_weighted_residuals() -> None:
    rng = np.random.default_rng(1)
    layout = VariableLayout((("a", 2), ("tau", 1)))
    t1 = ConstantTask(rng.normal(size=(4, 3)), rng.normal(size=4), np.array([1.0, 2.0, 0.5, 3.0]))
    t2 = ConstantTask(rng.normal(size=(2, 3)), rng.normal(size=2), 0.7)
    qp = QPFormulation(layout, [t1, t2]).build(context())
    for _ in range(5):
        x = rng.normal(size=3)
        expected = sum(np.sum(np.broadcast_to(t.weight, (t.dim,)) * (t.a @ x - t.b) ** 2)
                       for t in (t1, t2))
        assert qp.objective(x) == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(qp.H, qp.H.T)


def test_build_reuses_the_same_buffers_and_intersects_bounds() -> None:
    layout = VariableLayout((("tau", 3),))
    task = BlockTargetTask(layout, "tau", "target")
    form = QPFormulation(layout, [task], bounds=[EffortBound(layout, [5.0, np.inf, 2.0]),
                                                 EffortBound(layout, [1.0, 3.0, np.inf])])
    ctx = context()
    first = form.build(ctx)
    ids = [id(a) for a in (first.H, first.g, first.lb, first.ub)]
    second = form.build(ctx)
    assert second is first and ids == [id(a) for a in (second.H, second.g, second.lb, second.ub)]
    np.testing.assert_array_equal(second.ub, [1.0, 3.0, 2.0])
    np.testing.assert_array_equal(second.lb, [-1.0, -3.0, -2.0])


def test_a_term_with_the_wrong_shape_is_named() -> None:
    layout = VariableLayout((("tau", 3),))
    bad = ConstantTask(np.zeros((2, 2)), np.zeros(2), 1.0)
    with pytest.raises(ValueError, match="'constant'.*shape"):
        QPFormulation(layout, [bad]).build(context())


def test_layout_slices() -> None:
    layout = VariableLayout((("a", 2), ("tau", 3)))
    assert layout.size == 5 and layout.slice("tau") == slice(2, 5)
    with pytest.raises(KeyError):
        layout.slice("f")


class MovingBound:
    """A plug-in bound whose entries change between ticks (new index array)."""

    def __init__(self, indices: list[int], limit: float) -> None:
        self.name, self.indices, self.limit = "moving", np.asarray(indices), limit

    def bounds(self, ctx):
        n = len(self.indices)
        return np.full(n, -self.limit), np.full(n, self.limit)


def test_bounds_follow_their_indices_strided_and_reassigned() -> None:
    layout = VariableLayout((("tau", 5),))
    bound = MovingBound([0, 2, 4], 1.0)  # evenly spaced: applied on a strided view
    form = QPFormulation(layout, [BlockTargetTask(layout, "tau", "t5")], bounds=[bound])
    ctx = context()
    ctx.extras["t5"] = np.zeros(5)
    np.testing.assert_array_equal(form.build(ctx).ub, [1.0, np.inf, 1.0, np.inf, 1.0])
    bound.indices = np.array([3, 1])  # another array, not evenly increasing
    np.testing.assert_array_equal(form.build(ctx).ub, [np.inf, 1.0, np.inf, 1.0, np.inf])


class RecordingTask(ConstantTask):
    def __init__(self, name: str, fixed: bool, calls: list[str]) -> None:
        super().__init__(np.eye(2), np.zeros(2), 1.0)
        self.name, self.fixed_matrix, self.calls = name, fixed, calls

    def residual(self, ctx):
        self.calls.append(self.name)
        return self.a, self.b


def test_tasks_are_evaluated_in_the_order_given() -> None:
    """Fixed-matrix tasks are stacked after the moving ones, but each tick still calls the
    tasks in the user's order (one may leave a value in ctx.extras for the next)."""
    calls: list[str] = []
    layout = VariableLayout((("a", 2),))
    tasks = [RecordingTask("fixed first", True, calls), RecordingTask("moving", False, calls),
             RecordingTask("fixed last", True, calls)]
    form = QPFormulation(layout, tasks)
    ctx = context()
    form.build(ctx)
    calls.clear()
    form.build(ctx)
    assert calls == ["fixed first", "moving", "fixed last"]
    np.testing.assert_allclose(form.qp.H, 2 * 3 * np.eye(2))  # three identity tasks


@pytest.mark.parametrize("n_eq, n_in", [(0, 0), (2, 0), (0, 3), (2, 3)])
def test_max_violation_is_the_largest_residual_or_excess(n_eq: int, n_in: int) -> None:
    """The preallocated QP (its bounds in contiguous blocks) and one built from the
    caller's arrays report the same violation: max |A x - b|, the excess of C x over
    [l, u] and of x over [lb, ub], and 0 for a feasible x."""
    from wbc.qp.problem import DenseQP

    rng = np.random.default_rng(3)
    n = 4
    fast = DenseQP.zeros(n, n_eq, n_in)
    fast.A[:], fast.b[:] = rng.standard_normal((n_eq, n)), rng.standard_normal(n_eq)
    fast.C[:] = rng.standard_normal((n_in, n))
    fast.l[:], fast.u[:] = -0.5 - rng.random(n_in), 0.5 + rng.random(n_in)
    fast.lb[:], fast.ub[:] = -1.0, np.inf
    plain = DenseQP(*(np.array(getattr(fast, k)) for k in "H g A b C l u lb ub".split()))
    for _ in range(20):
        x = 2.0 * rng.standard_normal(n)
        expected = max([0.0, *np.abs(fast.A @ x - fast.b), *(fast.l - fast.C @ x),
                        *(fast.C @ x - fast.u), *(-1.0 - x)])
        assert fast.max_violation(x) == pytest.approx(expected, abs=1e-15)
        assert plain.max_violation(x) == pytest.approx(expected, abs=1e-15)
    if n_eq == 0:
        inside = np.zeros(n)  # 0 is inside every [l, u] and [lb, ub] drawn above
        assert fast.max_violation(inside) == plain.max_violation(inside) == 0.0

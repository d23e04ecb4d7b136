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

"""MPPI.solve on any state, goal and costmap: a finite solution or a clear ValueError."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from riskmap.grid import GridSpec
from riskmap.mppi import MPPI, MPPIConfig

CONFIG = MPPIConfig(num_samples=64, horizon=6, iterations=2)
SOLVERS = {backend: MPPI(CONFIG, backend=backend) for backend in ("numba", "torch")}
SHAPE = (8, 6)

extreme = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 3e38, 1e6, -0.0])
near = st.floats(-6.0, 6.0)
value = st.one_of(near, near, near, extreme, st.floats(allow_nan=True, allow_infinity=True))
cost = st.one_of(st.floats(0.0, 100.0), st.floats(-1e3, 1e3), extreme)
offsets = st.sampled_from([0.0, 5e5, 4e6, -4e6, 1e9])


@given(
    data=st.data(),
    batch=st.integers(1, 2),
    offset=st.tuples(offsets, offsets),
    backend=st.sampled_from(["numba", "numba", "torch"]),
    dtype=st.sampled_from([np.float32, np.float64]),
)
def test_any_problem_gives_a_finite_solution_or_a_clear_error(
    data: st.DataObject, batch: int, offset: tuple[float, float], backend: str, dtype: type
) -> None:
    x0 = data.draw(hnp.arrays(np.float64, (batch, 5), elements=value), label="x0")
    goal = data.draw(hnp.arrays(np.float64, (batch, 2), elements=value), label="goal")
    costmap = data.draw(hnp.arrays(np.float64, (batch, *SHAPE), elements=cost), label="costmap")
    grid = GridSpec(origin=(offset[0] - 2.0, offset[1] - 1.5), resolution=0.5, shape=SHAPE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # overflow in casts; float32 far out
        x0[:, :2] += offset
        goal += offset
        x0, goal = x0.astype(dtype), goal.astype(dtype)
        try:
            solution = SOLVERS[backend].solve(x0, goal, costmap, grid, seed=0)
        except ValueError as error:
            assert any(name in str(error) for name in ("x0", "goal", "costmap")), str(error)
            return
    for name in ("controls", "trajectory", "samples", "costs", "weights", "best_cost", "ess"):
        assert np.isfinite(getattr(solution, name)).all(), f"{name} is not finite"
    np.testing.assert_allclose(solution.weights.sum(axis=1), 1.0, rtol=1e-4)


@pytest.mark.parametrize("backend", ["numba", "torch"])
@pytest.mark.parametrize(
    ("v0", "cell_cost"), [(1e6, 1.0), (5.0, 3e38)], ids=["v0=1e6 m/s", "costmap=3e38"]
)
def test_the_issue_cases_give_no_nan(backend: str, v0: float, cell_cost: float) -> None:
    """Issue 19's two NaN solves (numba): a clear ValueError now, never a NaN plan (the torch
    backend, with exact tan and sin, rolls v0 = 1e6 m/s out finitely)."""
    grid = GridSpec(origin=(-2.0, -1.5), resolution=0.5, shape=SHAPE)
    x0 = np.array([[0.0, 0.0, 0.0, v0, 0.0]])
    costmap = np.full((1, *SHAPE), cell_cost)
    try:
        solution = SOLVERS[backend].solve(x0, np.array([[3.0, 1.0]]), costmap, grid)
    except ValueError as error:
        assert "non-finite" in str(error) or "x0" in str(error) or "costmap" in str(error)
        return
    assert backend == "torch", "the numba kernel's NaN must not come back"
    assert np.isfinite(solution.trajectory).all() and np.isfinite(solution.costs).all()

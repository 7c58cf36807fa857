"""The same problem at offset 0 and at UTM-sized coordinates (5e5, 4e6) m: the same plan.

Offsets and inputs are dyadic (exact in float64 after the shift), so the two problems are the
same problem: any difference would be error riskmap added. Before the re-centring, float32 solves
planned 0.5 m off on this problem (4.4 m on the benchmark's) with costs up to 57 apart.
"""

import numpy as np
import pytest
import torch

from riskmap.grid import GridSpec
from riskmap.mppi import MPPI, MPPIConfig, kernel

from .conftest import random_costmap

OFFSET = np.array([5e5, 4e6])
"""A UTM-sized offset [m] (easting, northing)."""


def _problem(offset: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, GridSpec]:
    grid = GridSpec.centered(center=tuple(offset), size_m=(40.0, 40.0), resolution=0.5)
    x0 = np.array([[0.25, -1.5, 0.5, 5.0, 0.0], [-6.0, 3.0, 2.0, 4.0, 0.1]])
    x0[:, :2] += offset
    goal = np.array([[15.0, 12.0], [-14.5, -9.25]]) + offset
    return x0, goal, random_costmap(grid, 2, seed=2), grid


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_same_plan_and_cost_at_a_utm_offset(backend: str, dtype: str) -> None:
    config = MPPIConfig.tiny().with_(dtype=dtype)
    near = MPPI(config, backend=backend).solve(*_problem(np.zeros(2)), seed=3)
    far = MPPI(config, backend=backend).solve(*_problem(OFFSET), seed=3)
    shift = np.array([*OFFSET, 0.0, 0.0, 0.0])
    assert far.trajectory.dtype == np.float64  # the plan is exact in the world frame
    np.testing.assert_allclose(far.trajectory - shift, near.trajectory, rtol=0, atol=1e-3)
    np.testing.assert_allclose(far.best_trajectory - shift, near.best_trajectory, atol=1e-3)
    np.testing.assert_allclose(far.controls, near.controls, rtol=0, atol=1e-6)
    np.testing.assert_allclose(far.best_cost, near.best_cost, rtol=0, atol=1e-6)
    np.testing.assert_allclose(far.costs, near.costs, rtol=0, atol=1e-6)
    np.testing.assert_allclose(far.weights, near.weights, rtol=0, atol=1e-6)
    # The samples are world positions in the solve's dtype: rounded once to its spacing there.
    spacing = float(np.spacing(np.array(OFFSET.max(), dtype=dtype)))
    np.testing.assert_allclose(
        far.samples[..., :2] - OFFSET, near.samples[..., :2], rtol=0, atol=spacing + 1e-3
    )


def test_torch_tensors_in_torch_tensors_out_at_an_offset() -> None:
    x0, goal, costmap, grid = _problem(OFFSET)
    far = MPPI(MPPIConfig.tiny(), backend="torch").solve(
        torch.from_numpy(x0), torch.from_numpy(goal), torch.from_numpy(costmap), grid, seed=3
    )
    near = MPPI(MPPIConfig.tiny(), backend="torch").solve(*_problem(np.zeros(2)), seed=3)
    assert isinstance(far.trajectory, torch.Tensor) and far.trajectory.dtype == torch.float64
    np.testing.assert_allclose(far.trajectory[..., :2].numpy() - OFFSET, near.trajectory[..., :2])


def test_the_kernel_sees_the_map_frame(monkeypatch: pytest.MonkeyPatch) -> None:
    """Re-centring happens once per solve outside the kernel: it gets a grid at (0, 0) and x0
    relative to the grid's origin (a benchmark-free check that the hot loop is unchanged)."""
    seen = {}
    original = kernel.solve_kernel

    def spy(x0, goal, costmap, grid, *args):  # type: ignore[no-untyped-def]
        seen.update(x0=x0.copy(), goal=goal.copy(), grid=grid.copy())
        return original(x0, goal, costmap, grid, *args)

    monkeypatch.setattr(kernel, "solve_kernel", spy)
    x0, goal, costmap, grid = _problem(OFFSET)
    MPPI(MPPIConfig.tiny()).solve(x0, goal, costmap, grid, seed=3)
    np.testing.assert_array_equal(seen["grid"], [0.0, 0.0, 0.5, 80, 80])
    np.testing.assert_array_equal(seen["x0"][:, :2], x0[:, :2] - grid.origin)
    np.testing.assert_array_equal(seen["goal"][:, :2], goal - grid.origin)
    np.testing.assert_array_equal(seen["goal"][:, 2:], [[1.0, 0.0], [1.0, 0.0]])  # yaw 0
    assert seen["x0"].dtype == np.float32


def test_float32_positions_far_out_warn() -> None:
    """float32 x0 at 4e6 m were rounded (0.25 m) before the solver saw them: say so."""
    x0, goal, costmap, grid = _problem(OFFSET)
    with pytest.warns(RuntimeWarning, match=r"x0 positions are float32 at 4e\+06 m.*0\.25 m"):
        MPPI(MPPIConfig.tiny()).solve(x0.astype(np.float32), goal, costmap, grid, seed=3)

"""The faster kernel gives the solutions of the implementation before it (fixed seeds)."""

from pathlib import Path

import numpy as np
import pytest

from riskmap.mppi import MPPI, MPPIConfig, kernel

from .conftest import random_costmap
from .reference_problem import FIELDS, reference_cases, solve_cases

REFERENCE = Path(__file__).parent / "data" / "reference_solve.npz"
TOLERANCE = {"float64": (1e-9, 1e-9), "float32": (1e-5, 1e-4)}
"""(rtol, atol) per solve dtype: float64 rounding, a few float32 ulps (a change of the
algorithm moves controls by 1e-2 and costs by whole cells)."""


def test_solutions_equal_the_reference_outputs() -> None:
    reference = np.load(REFERENCE)
    got = solve_cases()
    assert sorted(got) == sorted(reference.files)
    for key in reference.files:
        rtol, atol = TOLERANCE[key.split("/")[0].split("_")[1]]
        np.testing.assert_allclose(got[key], reference[key], rtol=rtol, atol=atol, err_msg=key)


def test_the_reference_exercises_the_off_map_cost() -> None:
    """The third problem's goal is off the map: some of its samples leave it."""
    _, config, (x0, goal, costmap, grid) = reference_cases()[0]
    solution = MPPI(config).solve(x0, goal, costmap, grid, seed=11)
    cells = grid.world_to_cell(np.asarray(solution.samples[2, :, :, :2]).reshape(-1, 2))
    assert not bool(np.all(grid.cell_in_bounds(cells)))


@pytest.mark.parametrize("B", [1, 3])
def test_both_schedules_give_the_same_bits(monkeypatch: pytest.MonkeyPatch, B: int) -> None:
    """Problems in parallel or samples in parallel: the same arithmetic per problem."""
    grid_case = reference_cases()[0]
    x0, goal, _, grid = grid_case[2]
    costmap = random_costmap(grid, B, seed=5)
    config = MPPIConfig.tiny()

    def run() -> object:
        return MPPI(config).solve(x0[:B], goal[:B], costmap, grid, seed=2)

    monkeypatch.setattr(kernel, "_solve_over_samples", kernel._solve_over_problems)
    over_problems = run()
    monkeypatch.undo()
    monkeypatch.setattr(kernel, "_solve_over_problems", kernel._solve_over_samples)
    over_samples = run()
    for field in (*FIELDS, "samples", "sample_controls"):
        np.testing.assert_array_equal(
            getattr(over_problems, field), getattr(over_samples, field), err_msg=field
        )

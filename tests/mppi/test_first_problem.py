"""``solve(..., first_problem=f)``: a share of a batch draws that batch's noise (data-parallel
training splits one batched solve across ranks)."""

import numpy as np
import pytest

from riskmap.mppi import MPPI, MPPIConfig

from .conftest import random_costmap

X0 = np.array(
    [
        [0.0, 0.0, 0.0, 5.0, 0.0],
        [-5.0, 3.0, 1.0, 3.0, 0.2],
        [2.0, -8.0, -2.5, 8.0, -0.4],
        [1.0, 1.0, 0.3, 4.0, 0.1],
    ]
)
GOAL = np.array([[15.0, 5.0], [-15.0, 10.0], [0.0, -18.0], [10.0, 10.0]])


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_a_share_solved_alone_equals_its_rows_of_the_whole_batch(grid, backend) -> None:
    config = MPPIConfig.tiny().with_(dtype="float64")
    costmap = random_costmap(grid, 4, seed=1)
    whole = MPPI(config, backend=backend).solve(X0, GOAL, costmap, grid, seed=7)
    tail = MPPI(config, backend=backend).solve(
        X0[2:], GOAL[2:], costmap[2:], grid, seed=7, first_problem=2
    )
    np.testing.assert_array_equal(tail.samples, whole.samples[2:])
    np.testing.assert_array_equal(tail.controls, whole.controls[2:])
    np.testing.assert_array_equal(tail.weights, whole.weights[2:])
    # without the offset the share draws problems 0 and 1's noise: other samples
    alone = MPPI(config, backend=backend).solve(X0[2:], GOAL[2:], costmap[2:], grid, seed=7)
    assert not np.allclose(alone.sample_controls, whole.sample_controls[2:])


def test_first_problem_must_be_a_non_negative_integer(grid) -> None:
    costmap = random_costmap(grid, 1, seed=1)
    with pytest.raises(ValueError, match="first_problem must be an integer >= 0, got -1"):
        MPPI(MPPIConfig.tiny()).solve(X0[:1], GOAL[:1], costmap, grid, first_problem=-1)

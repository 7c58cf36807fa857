"""The occupancy baseline on hand-made diff layers, and its threshold fit."""

import numpy as np
import pytest

from riskmap.costmaps.occupancy import (
    DIFF,
    OccupancyConfig,
    fit_height_threshold,
    occupancy_costmap,
)


def _features(diff: np.ndarray) -> np.ndarray:
    features = np.zeros((1, 12, *diff.shape), dtype=np.float32)
    features[0, DIFF] = diff
    return features


def test_tall_cell_is_inflated_and_low_cells_are_free() -> None:
    diff = np.zeros((21, 21))
    diff[10, 10] = 1.0  # a 1 m obstacle
    diff[2, 2] = 0.4  # below the 0.5 m threshold
    cost = occupancy_costmap(_features(diff), OccupancyConfig())[0]
    assert cost[10, 10] == 10.0
    assert cost[10, 12] == 10.0 and cost[12, 10] == 10.0  # inflated by about sigma
    assert cost[10, 18] == 0.0
    assert cost[2, 2] == 0.0
    assert set(np.unique(cost)) == {0.0, 10.0}


def test_flat_map_is_free() -> None:
    assert np.all(occupancy_costmap(_features(np.zeros((8, 8))), OccupancyConfig()) == 0.0)


def test_threshold_fit_is_the_expert_quantile() -> None:
    diffs = np.linspace(0.0, 1.0, 101)
    assert fit_height_threshold(diffs, max_expert_blocked=0.1) == pytest.approx(0.9)
    assert fit_height_threshold(np.zeros(10)) == 0.1  # the floor
    with pytest.raises(ValueError, match="no finite value"):
        fit_height_threshold(np.array([np.nan]))

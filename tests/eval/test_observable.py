"""What the maps can show: the expert's path over unknown cells, and the observable oracle
(hand-made maps)."""

import numpy as np
import pytest
import torch

from riskmap.eval.observable import ObservableOracleCostmapper, path_unknown_share
from riskmap.grid import GridSpec
from riskmap.mapping.features import FEATURE_INDEX, FEATURE_NAMES

GRID = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 4))  # 4 m x 4 m


def test_path_unknown_share_is_the_length_over_unknown_cells() -> None:
    unknown = np.zeros(GRID.shape)
    unknown[2:, :] = 1.0  # x in [2, 4) m unknown
    # along y = 0.5 from x = 0 to 4: half its 4 m over unknown cells
    assert path_unknown_share(np.array([[0.0, 0.5], [4.0, 0.5]]), unknown, GRID) == 0.5
    # from x = 1 to 8: 1 m known, 2 m unknown on the map, the rest off it (not counted)
    share = path_unknown_share(np.array([[1.0, 0.5], [8.0, 0.5]]), unknown, GRID)
    assert share == pytest.approx(2.0 / 3.0)
    assert np.isnan(path_unknown_share(np.array([[-5.0, -5.0], [-1.0, -1.0]]), unknown, GRID))
    standing = path_unknown_share(np.array([[3.5, 3.5], [3.5, 3.5]]), unknown, GRID)
    assert standing == 1.0
    with pytest.raises(ValueError, match=r"path must be finite \[T, 2\+\]"):
        path_unknown_share(np.array([[np.nan, 0.0]]), unknown, GRID)


def test_observable_oracle_is_the_truth_on_known_cells_and_the_prior_elsewhere() -> None:
    truth = torch.arange(16, dtype=torch.float32).reshape(1, 4, 4)
    features = torch.zeros(1, len(FEATURE_NAMES), 4, 4)
    features[0, FEATURE_INDEX["unknown"], 0, :] = 1.0  # the first row unseen
    features[0, FEATURE_INDEX["unknown"], 3, 3] = 1.0
    cost = ObservableOracleCostmapper(1.9).with_truth(truth).costmap(features)
    expected = truth.clone()
    expected[0, 0, :] = 1.9
    expected[0, 3, 3] = 1.9
    torch.testing.assert_close(cost, expected)
    with pytest.raises(ValueError, match="needs the true cost"):
        ObservableOracleCostmapper().costmap(features)
    with pytest.raises(ValueError, match="unknown_cost must be a finite number >= 0"):
        ObservableOracleCostmapper(-1.0)

"""The novelty score over a window of known cells (``novelty_window``): hand-computed means."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
from riskmap.costmaps.novelty import NoveltyCache, NoveltyPrior, smooth_over_known
from riskmap.data.normalization import NormalizationStats

TWO_CLUSTERS = np.array([[-1.0], [-1.0], [1.0], [1.0]])
"""One feature's training cells: centroids -1 and +1, radius 0 (as in test_novelty)."""
MAP = torch.tensor([3.0, 0.0, -1.0, 1.0]).reshape(1, 1, 2, 2)
"""Per-cell scores n = |3 - 1| = 2, 1, 0, 0."""


def test_the_window_mean_counts_only_known_cells() -> None:
    score = torch.tensor([[[4.0, 0.0, 2.0], [1.0, 8.0, 0.0], [0.0, 3.0, 6.0]]])  # [1, 3, 3]
    known = torch.tensor([[[True, True, False], [True, False, False], [False, True, True]]])
    got = smooth_over_known(score, known, window=3)
    # known cells: (0,0) 4, (0,1) 0, (1,0) 1, (2,1) 3, (2,2) 6; cells beyond the edge: none
    expected = torch.tensor(
        [
            [
                [(4 + 0 + 1) / 3, (4 + 0 + 1) / 3, 0 / 1],  # (0,2) sees (0,1) only
                [(4 + 0 + 1 + 3) / 4, (4 + 0 + 1 + 3 + 6) / 5, (0 + 3 + 6) / 3],
                [(1 + 3) / 2, (1 + 3 + 6) / 3, (3 + 6) / 2],
            ]
        ]
    )
    torch.testing.assert_close(got, expected)
    alone = torch.zeros(1, 3, 3, dtype=torch.bool)
    alone[0, 0, 0] = True
    far = smooth_over_known(score, alone, window=3)
    assert far[0, 2, 2] == 0.0 and far[0, 1, 1] == 4.0  # no known cell in the window: 0
    torch.testing.assert_close(smooth_over_known(score, known, window=1), score * known)


def test_a_window_of_one_is_the_cells_own_score() -> None:
    prior = NoveltyPrior(1, members=2, centroids=2, quantile=1.0, window=1)
    prior.fit(TWO_CLUSTERS, ["f"], None, seed=0)
    torch.testing.assert_close(prior.score(MAP), torch.tensor([[[2.0, 1.0], [0.0, 0.0]]]))


def test_a_window_of_three_averages_the_scores_and_reaches_the_members() -> None:
    config = CostmapNetConfig(
        kind="linear", members=2, anchor="none", novelty_scale=0.5, novelty_centroids=2,
        novelty_quantile=1.0, novelty_max_std=None, novelty_window=3,
    )  # fmt: skip
    net = build_costmap_net(config, in_channels=1)
    with torch.no_grad():
        net.weight.fill_(0.5)  # both members the same net: all their spread is the prior's
        net.bias.fill_(0.25)
    net.fit_novelty(TWO_CLUSTERS, ["f"], None, seed=0)
    assert net.novelty.window == 3
    # no unknown layer: every cell is known; each 3 x 3 window holds the whole 2 x 2 map
    torch.testing.assert_close(net.novelty.score(MAP), torch.full((1, 2, 2), 3.0 / 4.0))
    with torch.no_grad():
        members = net(MAP)[0]  # [E=2, 2, 2]
        torch.testing.assert_close(members.std(0, unbiased=False), torch.full((2, 2), 0.375))
        for e in range(2):
            torch.testing.assert_close(net.member(MAP, e)[0], members[e])


def test_unknown_cells_take_their_known_neighbours_score() -> None:
    names = ["height_low", "terrain", "slope", "unknown"]
    stats = NormalizationStats(tuple(names), mean=(0.0, 0.0, 0.0, 0.5), std=(1.0, 1.0, 1.0, 0.5))
    rng = np.random.default_rng(0)
    cells = rng.normal(size=(200, 4))
    cells[:, 3] = -1.0  # training cells known (unknown layer 0 -> standardized -1)
    per_cell = NoveltyPrior(4, members=2, centroids=4, quantile=0.75, window=1)
    per_cell.fit(cells, names, stats, seed=0)
    windowed = NoveltyPrior(4, members=2, centroids=4, quantile=0.75, window=5)
    windowed.load_state_dict(per_cell.state_dict())
    features = torch.from_numpy(rng.normal(size=(2, 4, 9, 7))).float()
    features[:, 3] = -1.0
    features[0, 2] += 8.0  # slope 8 standard deviations up: every known cell of map 0 is novel
    features[0, 3, 2:6, 1:5] = 1.0  # a block of unknown cells (layer 1 -> standardized +1)
    known = features[:, 3] < 0
    expected = smooth_over_known(per_cell.score(features), known, 5)
    torch.testing.assert_close(windowed.score(features), expected)
    assert float(windowed.score(features)[0, 3, 3]) > 0  # an unknown cell amid novel known ones


def test_the_window_defaults_to_three_and_old_runs_stay_per_cell() -> None:
    assert CostmapNetConfig().novelty_window == 3
    legacy = CostmapNetConfig.from_dict({"kind": "linear", "members": 2, "novelty_scale": 12.0})
    assert legacy.novelty_window == 1
    assert build_costmap_net(legacy, in_channels=1).novelty.window == 1


@pytest.mark.parametrize("value", [0, 2, -3, 3.0, True])
def test_a_bad_window_names_the_field(value: object) -> None:
    with pytest.raises(ValueError, match=r"novelty_window must be an odd integer >= 1 \[cells\]"):
        CostmapNetConfig(novelty_window=value)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="novelty_window"):
        smooth_over_known(torch.zeros(1, 2, 2), torch.ones(1, 2, 2, dtype=torch.bool), 4)


def test_a_changed_window_misses_the_cache() -> None:
    config = CostmapNetConfig(
        kind="linear", members=2, novelty_scale=0.5, novelty_centroids=2, novelty_quantile=1.0,
        novelty_window=1,
    )  # fmt: skip
    net = build_costmap_net(config, in_channels=1)
    net.fit_novelty(TWO_CLUSTERS, ["f"], None, seed=0)
    cache = NoveltyCache()
    first = cache.scores(net, MAP)
    assert first is not None
    net.novelty.window = 3
    second = cache.scores(net, MAP)
    assert second is not None
    torch.testing.assert_close(second, torch.full((1, 2, 2), 0.75))

"""The number of centroids the novelty score measures from (``novelty_centroids``): a coarse
cloud covers the gap between two training clusters, a finer one leaves it novel (hand-computed)."""

import numpy as np
import pytest
import torch

from riskmap.costmaps.networks import CostmapNetConfig
from riskmap.costmaps.novelty import NoveltyPrior


def _two_clusters() -> np.ndarray:
    """Training cells [100, 2]: 50 at (-1, 0) and 50 at (+1, 0). Mean (0, 0); std 1 along x and
    0 along y (a constant row keeps std 1), so the derived features are the cells themselves."""
    return np.array([[-1.0, 0.0]] * 50 + [[1.0, 0.0]] * 50)


def _score(prior: NoveltyPrior, xs: list[float]) -> list[float]:
    """n(x) of cells (x, 0): features [1, 2, 1, len(xs)]."""
    features = torch.tensor([[xs, [0.0] * len(xs)]], dtype=torch.float64)[:, :, None, :]
    return prior.score(features)[0, 0].tolist()


def test_one_centroid_covers_the_gap_between_two_clusters() -> None:
    # K = 1: the centroid is the mean (0, 0), every training cell at distance 1, radius 1 at any
    # quantile: the gap's middle (0, 0) scores max(0 - 1, 0) = 0, (3, 0) scores 3 - 1 = 2.
    prior = NoveltyPrior(2, 4, centroids=1, quantile=0.75).double()
    prior.fit(_two_clusters(), ["a", "b"], None, seed=0)
    assert _score(prior, [0.0, 0.5, 3.0]) == pytest.approx([0.0, 0.0, 2.0])


def test_two_centroids_leave_the_gap_novel() -> None:
    # K = 2: centroids at (-1, 0) and (+1, 0), radius 0: the gap's middle is 1 from both, (0.5, 0)
    # is 0.5 from (+1, 0), a training cell scores 0, (3, 0) is 2 from (+1, 0).
    prior = NoveltyPrior(2, 4, centroids=2, quantile=0.75).double()
    prior.fit(_two_clusters(), ["a", "b"], None, seed=0)
    assert _score(prior, [0.0, 0.5, 1.0, 3.0]) == pytest.approx([1.0, 0.5, 0.0, 2.0])


def test_the_default_is_1024_centroids() -> None:
    # measured (README "Ensembles and uncertainty"): 1024 against 256 on the tuning worlds
    assert CostmapNetConfig().novelty_centroids == 1024
    assert CostmapNetConfig.from_dict({"novelty_centroids": 256}).novelty_centroids == 256


def test_chunks_stay_cache_sized_and_give_the_same_scores() -> None:
    from riskmap.costmaps.novelty import SCORE_CHUNK, score_chunk_rows

    # 262 144 floats (1 MB of float32) per [rows, K] block, at most SCORE_CHUNK rows, at least 2
    assert score_chunk_rows(256) == SCORE_CHUNK == 1024
    assert score_chunk_rows(1024) == 256
    assert score_chunk_rows(4096) == 64
    assert score_chunk_rows(10**6) == 2
    # K 1024 (chunks of 256 rows): every row's score is its own distance minus radius, floored
    rng = np.random.default_rng(0)
    prior = NoveltyPrior(3, 2, centroids=1024, quantile=0.75)
    prior.fit(rng.normal(size=(3000, 3)), ["a", "b", "c"], None, seed=0)
    cells = torch.from_numpy(rng.normal(size=(700, 3)).astype(np.float32) * 2.0)
    derived = prior._derived(cells)
    expected = torch.cdist(derived.double(), prior.centroids.double()) - prior.radius.double()
    expected = expected.min(1).values.clamp(min=0.0)
    assert torch.allclose(prior._score_rows(derived).double(), expected, atol=1e-4)

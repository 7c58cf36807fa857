"""The faster novelty score (issue 18) gives the earlier path's bits: distinct cells first, only
the cells a window reads, ``amin``; and ``distinct_columns`` by hand."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from riskmap.costmaps.distinct import distinct_columns, distinct_rows
from riskmap.costmaps.novelty import SCORE_CHUNK, NoveltyPrior, smooth_over_known
from riskmap.data.normalization import NormalizationStats
from riskmap.mapping.features import FEATURE_NAMES

NAMES = tuple(FEATURE_NAMES)
"""The riskmap layers (heights, terrain, unknown last among them): the gated basis is used."""
STATS = NormalizationStats(NAMES, mean=(0.1,) * len(NAMES), std=(0.7,) * len(NAMES), clip=3.0)


def _previous_score(prior: NoveltyPrior, features: torch.Tensor) -> torch.Tensor:
    """``NoveltyPrior.score`` as it was at 552d7ee: every cell's derived features, then their
    distinct rows, distances by chunk with ``min(1).values``, the window over every cell."""
    B, C, nx, ny = features.shape
    cells = features.permute(0, 2, 3, 1).reshape(B * nx * ny, C)
    derived = (prior._raw(cells) - prior.center) / prior.spread
    rows, inverse = distinct_rows(derived)
    c_sq = (prior.centroids * prior.centroids).sum(1)
    per_row = rows.new_empty(len(rows))
    for first in range(0, len(rows), SCORE_CHUNK):
        x = rows[first : first + SCORE_CHUNK]
        d2 = torch.addmm(c_sq, x, prior.centroids.T, alpha=-2.0)
        d2.add_((x * x).sum(1, keepdim=True)).clamp_(min=0.0).sqrt_().sub_(prior.radius)
        per_row[first : first + SCORE_CHUNK] = d2.min(1).values.clamp_(min=0.0)
    score = per_row[inverse].reshape(B, nx, ny) * prior.fitted.to(cells.dtype)
    if prior.window == 1:
        return score
    pick = prior.unknown_pick.to(features.dtype)[None, :, None, None]
    known = (features * pick).sum(1) < prior.unknown_below
    return smooth_over_known(score, known, prior.window)


def _drive_like_maps(seed: int) -> torch.Tensor:
    """[2, 12, 60, 80] standardized maps shaped like a drive's: 80% unknown cells, most of them
    one fill row, a tenth with their own slope; known cells random, some at the clip, some -0."""
    rng = np.random.default_rng(seed)
    C = len(NAMES)
    u = NAMES.index("unknown")
    maps = rng.normal(size=(2, C, 60, 80)).astype(np.float32)
    maps[:, :, 5:20] = np.clip(maps[:, :, 5:20] * 3.0, -3.0, 3.0)  # some at +-clip
    maps[0, 0, 30:40, :10] = -0.0
    unknown = rng.random((2, 60, 80)) < 0.8
    fill = rng.normal(size=C).astype(np.float32)
    fill[u] = (1.0 - 0.1) / 0.7
    maps.transpose(0, 2, 3, 1)[unknown] = fill
    own = unknown & (rng.random((2, 60, 80)) < 0.1)
    maps[:, NAMES.index("slope")][own] = rng.normal(size=int(own.sum()))
    maps[:, u][~unknown] = (0.0 - 0.1) / 0.7
    return torch.from_numpy(maps)


@pytest.mark.parametrize("window", [1, 3, 5])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_score_is_the_previous_paths_bit_for_bit(window: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    prior = NoveltyPrior(len(NAMES), members=4, centroids=64, quantile=0.75, window=window)
    training = _drive_like_maps(seed + 10).permute(0, 2, 3, 1).reshape(-1, len(NAMES))
    prior.fit(training[rng.choice(len(training), 3000, replace=False)].numpy(), NAMES, STATS, 0)
    features = _drive_like_maps(seed)
    known = features[:, NAMES.index("unknown")] < prior.unknown_below
    assert int(known.sum()) > SCORE_CHUNK  # the known cells span more than one chunk
    got, expected = prior.score(features), _previous_score(prior, features)
    assert torch.equal(got.view(torch.int32), expected.view(torch.int32))
    assert (got > 0).any()
    alone = features[1:]  # as a drive scores its map (B = 1)
    assert torch.equal(
        prior.score(alone).view(torch.int32), _previous_score(prior, alone).view(torch.int32)
    )


def test_a_window_scores_only_the_known_cells(monkeypatch) -> None:
    # One feature (no unknown layer): every cell known, 3 distinct values of 6 cells.
    prior = NoveltyPrior(1, members=2, centroids=2, quantile=1.0, window=3)
    prior.fit(np.array([[-1.0], [-1.0], [1.0], [1.0]]), ["f"], None, seed=0)
    seen: list[int] = []
    score_rows = prior._score_rows

    def counted(derived: torch.Tensor) -> torch.Tensor:
        seen.append(len(derived))
        return score_rows(derived)

    monkeypatch.setattr(prior, "_score_rows", counted)
    x = torch.tensor([3.0, 3.0, 0.0, 3.0, 0.0, -1.0]).reshape(1, 1, 2, 3)
    prior.score(x)
    assert seen == [3]  # the distinct cells 3, 0, -1, once each
    # Mark cells unknown (a second, "unknown" layer at 1 >= 1/2): only the known are scored.
    names = ["height_low", "terrain", "unknown"]
    stats = NormalizationStats(tuple(names), mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0))
    prior = NoveltyPrior(3, members=2, centroids=2, quantile=1.0, window=3)
    cells = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [2.0, 1.0, 0.0]])
    prior.fit(cells, names, stats, seed=0)
    score_rows, seen[:] = prior._score_rows, []
    monkeypatch.setattr(prior, "_score_rows", counted)
    x = torch.zeros(1, 3, 2, 3)
    x[0, 0] = torch.tensor([[0.5, 1.5, 9.0], [2.5, 7.0, 8.0]])  # heights [m]
    x[0, 2, :, 1:] = 1.0  # the right two columns unknown: 2 known cells, both distinct
    got = prior.score(x)
    assert seen == [2]
    assert torch.equal(got, _previous_score(prior, x))


def test_distinct_columns_by_hand_and_on_a_collision(monkeypatch) -> None:
    cells = torch.tensor([[1.0, 0.0, 1.0, -0.0, 0.0], [2.0, 0.0, 2.0, 0.0, 0.0]])  # [C=2, n=5]
    distinct, inverse = distinct_columns(cells)
    assert distinct.shape == (3, 2)  # (1, 2), (0, 0) and (-0, 0): bit patterns, not values
    assert torch.equal(distinct[inverse].view(torch.int32), cells.T.view(torch.int32))
    assert inverse[0] == inverse[2] and inverse[1] == inverse[4] and inverse[1] != inverse[3]
    rows, rows_inverse = distinct_rows(cells.T.contiguous())
    assert torch.equal(rows, distinct) and torch.equal(rows_inverse, inverse)
    strided = torch.zeros(5, 2, 4)[:, :, 1].T  # [2, 5] with strides: all one cell
    assert len(distinct_columns(strided)[0]) == 1
    with pytest.raises(ValueError, match="cells must be a float32 or float64 tensor"):
        distinct_columns(torch.zeros(2, 3, dtype=torch.int64))
    real_unique = torch.unique

    def one_key(key: torch.Tensor, return_inverse: bool) -> tuple[torch.Tensor, torch.Tensor]:
        return real_unique(key[:1]), torch.zeros(len(key), dtype=torch.int64)

    monkeypatch.setattr(torch, "unique", one_key)  # every key the same: the check catches it
    distinct, inverse = distinct_columns(cells.double())
    assert torch.equal(distinct, cells.double().T) and inverse.tolist() == [0, 1, 2, 3, 4]


def test_a_rows_score_does_not_depend_on_its_chunk() -> None:
    # Every row scored alone (a one-row chunk) gets the bits it gets among all the rows.
    rng = np.random.default_rng(5)
    prior = NoveltyPrior(len(NAMES), members=4, centroids=64, quantile=0.75)
    training = _drive_like_maps(7).permute(0, 2, 3, 1).reshape(-1, len(NAMES))
    prior.fit(training[rng.choice(len(training), 3000, replace=False)].numpy(), NAMES, STATS, 0)
    rows = prior._derived(_drive_like_maps(8)[0, :, :20].reshape(len(NAMES), -1).T.contiguous())
    together = prior._score_rows(rows)  # [1600] in two chunks
    alone = torch.cat([prior._score_rows(rows[i : i + 1]) for i in range(len(rows))])
    assert torch.equal(alone.view(torch.int32), together.view(torch.int32))
    assert (together > 0).any()

"""The novelty prior: members disagree in proportion to a cell's distance off the training cloud."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from riskmap.costmaps.checkpoint import load_checkpoint, save_checkpoint
from riskmap.costmaps.cvar import cvar
from riskmap.costmaps.inference import InferenceEnsemble
from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
from riskmap.costmaps.novelty import (
    NoveltyCache,
    NoveltyPrior,
    distinct_rows,
    kmeans,
    member_slopes,
    novelty_basis,
    training_cells,
)
from riskmap.data.normalization import NormalizationStats
from riskmap.irl.trainer import StepMetrics, TrainConfig, Trainer
from riskmap.mppi import MPPIConfig

TWO_CLUSTERS = np.array([[-1.0], [-1.0], [1.0], [1.0]])
"""Training cells of one feature: standardized by their own mean 0 and std 1 they stay at -1
and +1, two centroids with radius 0."""


NAMES = ["height_low", "terrain", "slope", "unknown"]
STATS = NormalizationStats(tuple(NAMES), mean=(0.0, 0.0, 0.0, 0.7), std=(2.0, 4.0, 1.0, 0.5))


def test_the_basis_reads_heights_above_the_terrain() -> None:
    A, gated, unknown, below = novelty_basis(NAMES, STATS)
    # height_low row: z_h * 2 - z_t * 4 (metres above the terrain, up to a constant); terrain
    # row dropped; slope and unknown passed through; the height row gated by unknown, whose
    # standardized value at 1/2 is (0.5 - 0.7) / 0.5 = -0.4.
    expected = [[2, -4, 0, 0], [0, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    np.testing.assert_array_equal(A, expected)
    np.testing.assert_array_equal(gated, [1, 0, 0, 0])
    assert unknown == 3 and below == pytest.approx(-0.4)
    A, gated, unknown, _ = novelty_basis(NAMES, None)
    np.testing.assert_array_equal(A, np.eye(4))
    assert unknown == -1 and not gated.any()


def _cell(height_m: float, terrain_m: float, unknown: bool) -> list[float]:
    """One cell's standardized features under ``STATS``."""
    u = (float(unknown) - 0.7) / 0.5
    return [height_m / 2.0, terrain_m / 4.0, 0.3, u]


def test_a_hillside_scores_like_flat_ground() -> None:
    """Lifting a known cell's heights and terrain by the same metres leaves its score unchanged,
    and an unknown cell (heights are the fill 0 m) scores the same whatever the terrain."""
    rng = np.random.default_rng(0)
    train = [_cell(h, h - 0.1 * rng.random(), False) for h in rng.normal(size=150)]
    train += [_cell(0.0, t, True) for t in rng.normal(size=150)]
    prior = NoveltyPrior(4, members=2, centroids=6, quantile=0.5)
    prior.fit(np.array(train), NAMES, STATS, seed=0)
    cells = [
        _cell(1.5, 0.5, False),  # 1 m above the terrain
        _cell(4.5, 3.5, False),  # the same, 3 m up a hill
        _cell(0.0, 0.0, True),  # unknown, flat
        _cell(0.0, 6.0, True),  # unknown, 6 m up a hill
        _cell(20.0, 19.0, False),  # 20 m up: height clipped to 10 m, terrain 19 m not
        _cell(0.0, 0.0, False),  # known, flat, on the terrain
    ]
    x = torch.tensor(cells, dtype=torch.float32).T.reshape(1, 4, 3, 2)
    score = prior.score(x.clamp(-STATS.clip, STATS.clip))[0].flatten()
    assert float(score[0]) > 0.5  # 1 m above the terrain: off the cloud (not vacuous)
    assert float(score[1]) == pytest.approx(float(score[0]), abs=1e-5)
    assert float(score[3]) == pytest.approx(float(score[2]), abs=1e-5)
    # at the clip the height above the terrain is unknowable (10 - 19 = -9 m is not it): read as
    # 0 m, like a cell on the terrain
    assert float(score[4]) == pytest.approx(float(score[5]), abs=1e-5)


def test_slopes_are_normal_quantiles_with_mean_0_and_std_1() -> None:
    s = member_slopes(4, seed=3)
    # Phi^-1(1/8, 3/8, 5/8, 7/8) = -+1.1503, -+0.3186; population std 0.8440 -> 1.3629, 0.3775
    np.testing.assert_allclose(np.sort(s), [-1.3629, -0.3775, 0.3775, 1.3629], atol=1e-4)
    assert abs(s.mean()) < 1e-12 and abs(s.std() - 1) < 1e-12
    np.testing.assert_array_equal(np.sort(member_slopes(2, seed=0)), [-1.0, 1.0])
    np.testing.assert_array_equal(member_slopes(1, seed=0), [0.0])
    np.testing.assert_array_equal(s, member_slopes(4, seed=3))  # seeded


def test_kmeans_finds_both_clusters_whatever_the_seed() -> None:
    for seed in range(5):
        centroids = kmeans(TWO_CLUSTERS, 2, seed)
        np.testing.assert_array_equal(np.sort(centroids[:, 0]), [-1.0, 1.0])
    assert kmeans(TWO_CLUSTERS, 3, 0).shape == (2, 1)  # two distinct cells: two centroids


def test_the_score_is_the_distance_outside_the_nearest_centroid() -> None:
    prior = NoveltyPrior(1, members=2, centroids=2, quantile=1.0)
    x = torch.tensor([3.0, 0.0, -1.0, 1.0]).reshape(1, 1, 2, 2)
    torch.testing.assert_close(prior.score(x), torch.zeros(1, 2, 2))  # unfitted: 0
    prior.fit(TWO_CLUSTERS, ["f"], None, seed=0)
    # centroids -1 and +1, radius 0: |3 - 1| = 2, |0 - +-1| = 1, 0 on the centroids
    torch.testing.assert_close(prior.score(x), torch.tensor([[[2.0, 1.0], [0.0, 0.0]]]))


def _linear_with_novelty(scale: float, max_std: float | None = None) -> torch.nn.Module:
    config = CostmapNetConfig(
        kind="linear",
        members=2,
        anchor="none",
        novelty_scale=scale,
        novelty_centroids=2,
        novelty_quantile=1.0,
        novelty_max_std=max_std,
        novelty_window=1,  # per cell: the hand-computed values below (windows: test_novelty_window)
    )
    net = build_costmap_net(config, in_channels=1)
    with torch.no_grad():
        net.weight.fill_(0.5)
        net.bias.fill_(0.25)
    net.fit_novelty(TWO_CLUSTERS, ["f"], None, seed=0)
    return net


def test_members_disagree_off_the_training_cloud_and_agree_on_it() -> None:
    net = _linear_with_novelty(scale=0.5)
    x = torch.tensor([3.0, 0.0, -1.0, 1.0]).reshape(1, 1, 2, 2)
    members = net(x)[0]  # [E=2, 2, 2]
    trained = 0.5 * x[0, 0] + 0.25
    s = net.novelty.slopes  # a permutation of -1, +1
    # member e = 0.5 x + 0.25 + 0.5 s_e n(x), n = 2, 1, 0, 0
    n = torch.tensor([[2.0, 1.0], [0.0, 0.0]])
    for e in range(2):
        torch.testing.assert_close(members[e], trained + 0.5 * s[e] * n)
        torch.testing.assert_close(net.member(x, e)[0], members[e])
    torch.testing.assert_close(members.std(0, unbiased=False), 0.5 * n)  # spread = 0.5 n
    # nu = 0 fuses the trainable nets alone; nu = 0.9 adds the novelty premium (E = 2: the max)
    torch.testing.assert_close(cvar(members, 0.0), trained)
    torch.testing.assert_close(cvar(members, 0.9), trained + 0.5 * n)


def test_the_bound_saturates_the_spread_and_keeps_nu_0() -> None:
    """With max_std m the spread is m tanh(0.5 n / m): n = 2, 1, 0, 0 at scale 0.5, m = 0.5."""
    net = _linear_with_novelty(scale=0.5, max_std=0.5)
    x = torch.tensor([3.0, 0.0, -1.0, 1.0]).reshape(1, 1, 2, 2)
    members = net(x)[0]  # [E=2, 2, 2]
    n = torch.tensor([[2.0, 1.0], [0.0, 0.0]])
    spread = 0.5 * torch.tanh(0.5 * n / 0.5)  # [[0.381, 0.231], [0, 0]], below 0.5 n
    torch.testing.assert_close(members.std(0, unbiased=False), spread)
    for e in range(2):
        torch.testing.assert_close(net.member(x, e)[0], members[e])
    torch.testing.assert_close(cvar(members, 0.0), 0.5 * x[0, 0] + 0.25)  # nu = 0 unchanged
    far = torch.full((1, 1, 1, 1), 1e4)  # 1e4 units off the cloud: the spread stays below m
    with torch.no_grad():
        assert float(net(far)[0].std(0, unbiased=False).max()) == pytest.approx(0.5)
        unbounded = _linear_with_novelty(scale=0.5)(far)[0].std(0, unbiased=False).max()
    assert float(unbounded) == pytest.approx(0.5 * (1e4 - 1))


def test_the_default_bound_reaches_the_net_and_old_runs_stay_unbounded() -> None:
    config = CostmapNetConfig(kind="linear", members=2, novelty_centroids=2)
    assert config.novelty_max_std == 8.0
    assert build_costmap_net(config, in_channels=1).novelty.max_std == 8.0
    legacy = CostmapNetConfig.from_dict({"kind": "linear", "members": 2, "novelty_scale": 12.0})
    assert legacy.novelty_max_std is None  # runs trained before the bound had none


def test_no_novelty_prior_leaves_the_members_alone() -> None:
    off = build_costmap_net(CostmapNetConfig(kind="linear", members=2, novelty_scale=0.0), 1)
    assert off.novelty is None
    with pytest.raises(ValueError, match="no novelty prior"):
        off.fit_novelty(TWO_CLUSTERS, ["f"], None, seed=0)
    legacy = CostmapNetConfig.from_dict({"kind": "linear", "members": 2})
    assert legacy.novelty_scale == 0.0  # checkpoints older than the prior ran without it


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("novelty_scale", -1.0, "novelty_scale must be a finite number >= 0"),
        ("novelty_centroids", 0, "novelty_centroids must be an integer >= 1"),
        ("novelty_quantile", 0.0, r"novelty_quantile must be in \(0, 1\]"),
        ("novelty_quantile", 1.5, r"novelty_quantile must be in \(0, 1\]"),
        ("novelty_max_std", 0.0, "novelty_max_std must be a finite number > 0 or None"),
        ("novelty_max_std", float("inf"), "novelty_max_std must be a finite number > 0 or None"),
    ],
)
def test_bad_novelty_options_name_the_field(field: str, value: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        CostmapNetConfig(**{field: value})


def test_the_fast_forward_includes_the_novelty_prior() -> None:
    torch.manual_seed(0)
    config = CostmapNetConfig(kind="resnet_sigmoid", members=3, novelty_centroids=8)
    net = build_costmap_net(config, in_channels=12)
    names = [f"f{c}" for c in range(12)]
    net.fit_novelty(np.random.default_rng(0).normal(size=(300, 12)), names, None, seed=1)
    x = 2.0 * torch.randn(2, 12, 20, 20)
    net.eval()
    fast = InferenceEnsemble(net, tile_cells=8)(x)
    torch.testing.assert_close(fast, net(x), rtol=0, atol=1e-5)
    assert float(net.novelty.score(x).max()) > 0


def test_training_cells_are_interior_and_seeded() -> None:
    maps = [np.full((2, 6, 6), 9.0) for _ in range(2)]
    for m in maps:
        m[:, 2:4, 2:4] = 1.0  # the interior inside a 2-cell border
    cells = training_cells(maps, num_maps=2, border=2, seed=0)
    assert cells.shape == (8, 2) and np.all(cells == 1.0)  # 4 interior cells per map, <= budget
    small = training_cells([np.zeros((2, 3, 3))], num_maps=1, border=2, seed=0)
    assert small.shape == (9, 2)  # a map no larger than its border: every cell


def test_the_trainer_fits_once_and_a_resume_keeps_the_fit(tmp_path) -> None:
    rng = np.random.default_rng(0)
    samples = [{"features": rng.normal(size=(1, 24, 24)).astype(np.float32)} for _ in range(3)]
    config = TrainConfig(
        model=CostmapNetConfig(kind="linear", members=2, novelty_centroids=4, bootstrap=1.0),
        mppi=MPPIConfig.irl().with_(num_samples=16, iterations=1),
        batch_size=3,
    )

    def quiet(trainer: Trainer) -> Trainer:
        trainer.train_step = lambda batch, members, mppi_seed: StepMetrics(0, 0, 0, len(batch))  # type: ignore[method-assign]
        return trainer

    first = quiet(Trainer(config, ["f"]))
    assert not bool(first.net.novelty.fitted)
    first.train_epoch(samples)  # type: ignore[arg-type]
    assert bool(first.net.novelty.fitted)
    expected = NoveltyPrior(1, 2, 4, config.model.novelty_quantile)
    cells = training_cells((s["features"] for s in samples), 3, border=10, seed=config.seed)
    expected.fit(cells, ["f"], None, seed=config.seed)
    torch.testing.assert_close(first.net.novelty.centroids, expected.centroids)
    save_checkpoint(first.state_dict(), tmp_path / "ckpt.pt")

    resumed = quiet(Trainer(config, ["f"]))
    resumed.load_state_dict(load_checkpoint(tmp_path / "ckpt.pt"))
    torch.testing.assert_close(resumed.net.novelty.centroids, first.net.novelty.centroids)

    def no_refit(*args: object) -> None:
        raise AssertionError("a resumed run must keep the checkpoint's novelty fit")

    resumed.net.fit_novelty = no_refit  # type: ignore[method-assign]
    resumed.train_epoch(samples)  # type: ignore[arg-type]


def test_distinct_rows_by_hand_and_on_a_collision() -> None:
    rows = torch.tensor([[1.0, 2.0], [0.0, 0.0], [1.0, 2.0], [-0.0, 0.0], [0.0, 0.0]])
    distinct, inverse = distinct_rows(rows)
    assert len(distinct) == 3  # (1, 2), (0, 0) and (-0, 0): bit patterns, not values
    assert torch.equal(distinct[inverse].view(torch.int32), rows.view(torch.int32))
    assert inverse[0] == inverse[2] and inverse[1] == inverse[4] and inverse[1] != inverse[3]
    with pytest.raises(ValueError, match="rows must be a float32 or float64 tensor"):
        distinct_rows(torch.zeros(3, dtype=torch.int64).reshape(3, 1))


def test_a_hash_collision_keeps_every_row(monkeypatch) -> None:
    # Every key the same (a collision of all rows): the bit check must catch it.
    real_unique = torch.unique

    def one_key(key: torch.Tensor, return_inverse: bool) -> tuple[torch.Tensor, torch.Tensor]:
        return real_unique(key[:1]), torch.zeros(len(key), dtype=torch.int64)

    monkeypatch.setattr(torch, "unique", one_key)
    rows = torch.tensor([[1.0], [2.0], [1.0]])
    distinct, inverse = distinct_rows(rows)
    assert torch.equal(distinct, rows) and inverse.tolist() == [0, 1, 2]


def test_the_score_of_repeated_cells_is_each_cells_own_bit_for_bit() -> None:
    # A map of mostly repeated cells (like a drive's unknown ones) scores the same bits as
    # every cell scored on its own (the chunked distances over all rows, as before).
    rng = np.random.default_rng(3)
    names = ["height_low", "terrain", "slope", "unknown"]
    prior = NoveltyPrior(4, members=3, centroids=16, quantile=0.75)
    prior.fit(rng.normal(size=(400, 4)), names, STATS, seed=0)
    features = torch.from_numpy(rng.normal(size=(2, 4, 70, 90)).astype(np.float32))
    features[:, :, 10:60, 5:80] = features[:, :, :1, :1]  # one repeated row
    features[:, 3, ::3] = 5.0  # unknown cells: their heights are gated
    cells = features.permute(0, 2, 3, 1).reshape(-1, 4)
    derived = (prior._raw(cells) - prior.center) / prior.spread
    expected = prior._score_rows(derived).reshape(2, 70, 90)
    assert len(distinct_rows(derived)[0]) < len(derived) // 2
    assert torch.equal(prior.score(features), expected)


def test_the_cache_scores_each_map_once_and_afresh_after_a_refit() -> None:
    net = _linear_with_novelty(scale=0.5)
    cache = NoveltyCache()
    x = torch.tensor([3.0, 0.0, -1.0, 1.0]).reshape(1, 1, 2, 2)
    y = torch.tensor([0.0, 2.0, -4.0, 1.0]).reshape(1, 1, 2, 2)
    first = cache.scores(net, torch.cat([x, y]))  # [2, 2, 2]
    assert first is not None and len(cache) == 2
    torch.testing.assert_close(first[0], torch.tensor([[2.0, 1.0], [0.0, 0.0]]), rtol=0, atol=0)
    torch.testing.assert_close(first[1], net.novelty.score(y)[0], rtol=0, atol=0)
    again = cache.scores(net, torch.cat([y, x.clone()]))  # the same maps, hits
    assert again is not None and len(cache) == 2 and torch.equal(again, first.flip(0))
    net.novelty.radius.fill_(0.5)  # a changed prior (a refit, a loaded checkpoint) misses
    after = cache.scores(net, x)
    assert after is not None and len(cache) == 1
    torch.testing.assert_close(after[0], torch.tensor([[1.5, 0.5], [0.0, 0.0]]))


def test_a_full_cache_scores_without_storing() -> None:
    net = _linear_with_novelty(scale=0.5)
    cache = NoveltyCache(max_maps=1)
    x = torch.tensor([3.0, 0.0, -1.0, 1.0]).reshape(1, 1, 2, 2)
    scores = cache.scores(net, torch.cat([x, x + 1.0]))
    assert scores is not None and len(cache) == 1
    torch.testing.assert_close(scores[1], net.novelty.score(x + 1.0)[0], rtol=0, atol=0)
    off = build_costmap_net(CostmapNetConfig(kind="linear", members=2, novelty_scale=0.0), 1)
    assert cache.scores(off, x) is None
    with pytest.raises(ValueError, match="max_maps"):
        NoveltyCache(max_maps=-1)


def _reference_kmeans(cells: np.ndarray, k: int, seed: int) -> np.ndarray:
    """The earlier Lloyd loop: each centroid the mean of the rows x[nearest == j]."""
    from riskmap.costmaps.novelty import KMEANS_ITERATIONS

    x = torch.from_numpy(cells)
    distinct = np.unique(cells, axis=0)
    rng = np.random.default_rng(seed)
    centroids = torch.from_numpy(
        distinct[rng.choice(len(distinct), min(k, len(distinct)), replace=False)]
    )
    for _ in range(KMEANS_ITERATIONS):
        nearest = torch.cdist(x, centroids).argmin(1)
        for j in range(len(centroids)):
            own = x[nearest == j]
            if len(own):
                centroids[j] = own.mean(0)
    return centroids.numpy()


@pytest.mark.parametrize("k", [3, 40])
def test_kmeans_is_the_masked_loop_bitwise(k: int) -> None:
    """Grouping the cells by one stable sort gives the masked loop's centroids bit for bit (40
    centroids on 4 clusters of 300 cells)."""
    rng = np.random.default_rng(5)
    cells = np.concatenate([rng.normal(size=(300, 4)) + 4.0 * i for i in range(4)])
    np.testing.assert_array_equal(kmeans(cells, k, seed=2), _reference_kmeans(cells, k, seed=2))

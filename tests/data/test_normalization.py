"""Normalization statistics: streaming equals batch, standardized interiors, clipping, files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from riskmap.data import DrivingDataset, NormalizationStats
from riskmap.data.format import NORMALIZATION_FILE
from riskmap.data.normalization import MIN_STD
from riskmap.mapping.features import FEATURE_NAMES
from tests.data._synthetic import make_sample, open_writer, write_split

B = 10  # border cells


def test_training_interior_is_standardized(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 4)
    dataset = DrivingDataset(root)
    interior = torch.stack([dataset[i]["features"][:, B:-B, B:-B] for i in range(len(dataset))])
    per_channel = interior.permute(1, 0, 2, 3).reshape(12, -1).double()  # [C, N]
    unknown = FEATURE_NAMES.index("unknown")
    varying = [c for c in range(12) if c != unknown]
    np.testing.assert_allclose(per_channel[varying].mean(1).numpy(), 0.0, atol=1e-6)
    np.testing.assert_allclose(per_channel[varying].std(1, correction=0).numpy(), 1.0, rtol=1e-5)
    # The constant channel maps to 0 (std set to 1, not a tiny divisor).
    assert dataset.stats is not None and dataset.stats.std[unknown] == 1.0
    np.testing.assert_array_equal(per_channel[unknown].numpy(), 0.0)


def test_streaming_matches_batch_float64() -> None:
    rng = np.random.default_rng(3)
    maps = [rng.normal(5.0, 2.0, size=(3, 25 + i, 24)) for i in range(5)]
    stats = NormalizationStats.compute(iter(maps), ("a", "b", "c"), border_cells=2)
    pooled = np.concatenate([m[:, 2:-2, 2:-2].reshape(3, -1) for m in maps], axis=1)
    np.testing.assert_allclose(stats.mean, pooled.mean(1), rtol=1e-12)
    np.testing.assert_allclose(stats.std, pooled.std(1), rtol=1e-12)
    assert stats.num_samples == 5


def test_hand_computed_stats_nonfinite_as_zero_and_border_ignored() -> None:
    # One channel, 4 x 4, border 1: interior cells [1:3, 1:3] = 1, 3, nan, 4 -> 1, 3, 0, 4.
    f = np.full((1, 4, 4), 100.0)
    f[0, 1:3, 1:3] = [[1.0, 3.0], [np.nan, 4.0]]
    stats = NormalizationStats.compute([f], ("a",), border_cells=1)
    assert stats.mean == (2.0,)
    assert stats.std == pytest.approx((np.sqrt(2.5),))


def test_apply_standardizes_clips_and_zeroes_nonfinite() -> None:
    stats = NormalizationStats(feature_names=("a", "b"), mean=(1.0, -2.0), std=(2.0, 0.5))
    x = np.array([[[1.0, 3.0, 100.0, -100.0]], [[np.nan, np.inf, -2.0, -2.5]]], np.float32)
    expected = np.array([[[0.0, 1.0, 5.0, -5.0]], [[4.0, 4.0, 0.0, -1.0]]], np.float32)
    np.testing.assert_array_equal(stats.apply(x), expected)
    out_t = stats.apply(torch.from_numpy(x)[None])  # [B=1, C, nx, ny] tensors too
    np.testing.assert_array_equal(out_t[0].numpy(), expected)
    with pytest.raises(ValueError, match=r"C=2"):
        stats.apply(np.zeros((3, 2, 2)))


def test_constant_channel_gets_unit_std() -> None:
    stats = NormalizationStats.compute([np.zeros((1, 5, 5))], ("u",), border_cells=0)
    assert stats.std == (1.0,) and MIN_STD > 0


def test_compute_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match=r"empty"):
        NormalizationStats.compute([], ("a",))
    with pytest.raises(ValueError, match=r"border_cells=10"):
        NormalizationStats.compute([np.zeros((1, 20, 30))], ("a",))
    with pytest.raises(ValueError, match=r"features\[0\] must be \[C=2"):
        NormalizationStats.compute([np.zeros((1, 30, 30))], ("a", "b"))


def test_save_load_round_trip_and_damage(tmp_path: Path) -> None:
    stats = NormalizationStats(feature_names=("a",), mean=(0.1,), std=(0.3,), num_samples=4)
    path = stats.save(tmp_path)
    assert path == tmp_path / NORMALIZATION_FILE
    assert NormalizationStats.load(tmp_path) == stats
    path.write_text("{not json")
    with pytest.raises(ValueError, match=r"normalization.json.*damaged"):
        NormalizationStats.load(tmp_path)
    with pytest.raises(ValueError, match=r"do not exist"):
        NormalizationStats.load(tmp_path / "elsewhere")


def test_stale_or_missing_statistics_refused(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 2)
    writer = open_writer(root)  # a resumed run adds a sample: the old statistics are deleted
    sample, truth = make_sample(5)
    writer.write(sample, truth)
    assert not (root / NORMALIZATION_FILE).exists()
    with pytest.raises(ValueError, match=r"finalize"):
        DrivingDataset(root)
    writer.finalize()
    assert json.loads((root / NORMALIZATION_FILE).read_text())["num_samples"] == 3
    assert len(DrivingDataset(root)) == 3
    # Statistics over fewer samples than the folder holds are stale.
    stats = NormalizationStats.load(root)
    NormalizationStats(stats.feature_names, stats.mean, stats.std, num_samples=2).save(root)
    with pytest.raises(ValueError, match=r"stale"):
        DrivingDataset(root)


def test_stats_for_other_features_refused(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 1)
    other = NormalizationStats(feature_names=("a",), mean=(0.0,), std=(1.0,))
    with pytest.raises(ValueError, match=r"stats are for the features"):
        DrivingDataset(root, stats=other)

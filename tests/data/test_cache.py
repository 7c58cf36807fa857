"""``CachedSamples``: each sample loads once within the budget, and training on the cache gives
bitwise the networks of training on the files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from riskmap.data.cache import CachedSamples, item_bytes
from tests.data._synthetic import make_sample, open_writer


class _Counting:
    """Samples that build a fresh item (its own tensors) on every read, counting the reads."""

    stats = "the wrapped samples' stats"

    def __init__(self, count: int) -> None:
        self.reads = [0] * count

    def __len__(self) -> int:
        return len(self.reads)

    def __getitem__(self, index: int) -> dict:
        self.reads[index] += 1
        return {"features": torch.full((2, 3, 4), float(index)), "expert": np.zeros((5, 5))}


def test_each_sample_loads_once_and_later_reads_return_the_same_item() -> None:
    samples = _Counting(3)
    cached = CachedSamples(samples, max_bytes=10**6)
    first = [cached[i] for i in range(3)]
    again = [cached[i] for i in (2, 0, 1, -1)]
    assert samples.reads == [1, 1, 1]
    assert again[0] is first[2] and again[1] is first[0] and again[3] is first[2]
    assert len(cached) == 3 and cached.cached == 3
    # 2 * 3 * 4 float32 (96 B) + 5 * 5 float64 (200 B) per item
    assert item_bytes(first[0]) == 296 and cached.kept_bytes == 3 * 296
    assert cached.stats == "the wrapped samples' stats"  # attributes pass through


def test_past_the_budget_samples_load_on_every_read() -> None:
    samples = _Counting(3)
    cached = CachedSamples(samples, max_bytes=2 * 296)  # room for two items
    for _ in range(3):
        values = [float(cached[i]["features"][0, 0, 0]) for i in range(3)]
    assert values == [0.0, 1.0, 2.0]
    assert samples.reads == [1, 1, 3] and cached.cached == 2
    none = CachedSamples(_Counting(1), max_bytes=0)
    none[0], none[0]
    assert none.samples.reads == [2]


@pytest.mark.parametrize("bad", [-1, 1.5, True, None])
def test_a_bad_budget_is_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="max_bytes must be an integer >= 0"):
        CachedSamples(_Counting(1), max_bytes=bad)  # type: ignore[arg-type]
    with pytest.raises(IndexError, match="out of range for 1 samples"):
        CachedSamples(_Counting(1), max_bytes=0)[1]


def test_training_from_the_cache_gives_the_networks_of_training_from_the_files(
    tmp_path: Path,
) -> None:
    """Two epochs of ``train_run`` (the novelty prior fitted on the first pass, which fills the
    cache; the second epoch all hits) against ``cache_mb=0`` (every read decodes its file)."""
    from riskmap.costmaps.checkpoint import load_checkpoint
    from riskmap.costmaps.networks import CostmapNetConfig
    from riskmap.irl.run import train_run
    from riskmap.irl.trainer import TrainConfig
    from riskmap.mppi.config import MPPIConfig

    writer = open_writer(tmp_path / "train")
    for i in range(4):
        writer.write(*make_sample(i))
    writer.finalize()
    config = TrainConfig(
        model=CostmapNetConfig(kind="resnet_sigmoid", members=2, hidden=2),
        mppi=MPPIConfig.irl().with_(num_samples=32, iterations=1, route_iterations=1),
        epochs=2,
        batch_size=2,
        validation_samples=2,
    )
    train_run(config, tmp_path / "train", tmp_path / "cached", threads=1)
    train_run(config, tmp_path / "train", tmp_path / "files", threads=1, cache_mb=0)
    nets = [load_checkpoint(tmp_path / r / "checkpoint.pt")["net"] for r in ("cached", "files")]
    for key in nets[1]:
        assert torch.equal(nets[0][key], nets[1][key]), key
    with pytest.raises(ValueError, match="--cache-mb must be an integer >= 0"):
        train_run(config, tmp_path / "train", tmp_path / "bad", cache_mb=-1)

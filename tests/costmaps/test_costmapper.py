"""Every method behind one interface: learned (from a checkpoint), occupancy, oracle."""

import pytest
import torch

from riskmap.costmaps.checkpoint import save_checkpoint
from riskmap.costmaps.costmapper import (
    LearnedCostmapper,
    OccupancyCostmapper,
    OracleCostmapper,
    load_learned,
)
from riskmap.costmaps.networks import CostmapNetConfig
from riskmap.data.normalization import NormalizationStats
from riskmap.irl.trainer import TrainConfig, Trainer
from riskmap.mapping.features import FEATURE_NAMES


def _raw_features() -> torch.Tensor:
    torch.manual_seed(0)
    return torch.rand(2, len(FEATURE_NAMES), 16, 16) * 2.0


def test_learned_costmapper_standardizes_and_fuses_like_the_trainer(tmp_path) -> None:
    config = TrainConfig(model=CostmapNetConfig(kind="resnet", members=3, hidden=2))
    trainer = Trainer(config, FEATURE_NAMES)
    stats = NormalizationStats(FEATURE_NAMES, mean=(0.5,) * 12, std=(2.0,) * 12)
    state = trainer.state_dict() | {"normalization": stats.to_json()}
    save_checkpoint(state, tmp_path / "run.pt")
    mapper = load_learned(tmp_path / "run.pt")
    features = _raw_features()
    for nu in (-0.9, 0.0, 0.9):
        expected = trainer.costmaps(stats.apply(features), nu)
        torch.testing.assert_close(mapper.costmap(features, nu), expected)
    assert mapper.name == "resnet"
    with pytest.raises(ValueError, match="no normalization"):
        LearnedCostmapper.from_checkpoint(trainer.state_dict())


def test_occupancy_and_oracle_share_the_interface() -> None:
    features = _raw_features()
    occupancy = OccupancyCostmapper().costmap(features, nu=0.9)
    assert occupancy.shape == (2, 16, 16)
    truth = torch.rand(2, 16, 16)
    torch.testing.assert_close(OracleCostmapper(truth).costmap(features), truth)
    torch.testing.assert_close(OracleCostmapper().with_truth(truth).costmap(features), truth)
    with pytest.raises(ValueError, match=r"truth of maps \(2, 16, 16\)"):
        OracleCostmapper(truth).costmap(features[:1])
    with pytest.raises(ValueError, match="needs the true cost"):
        OracleCostmapper().costmap(features)


def test_zero_costmapper_is_all_zeros_of_the_feature_grid() -> None:
    from riskmap.costmaps.costmapper import ZeroCostmapper

    features = torch.randn(3, 12, 7, 5)  # [B, C, nx, ny]
    cost = ZeroCostmapper().costmap(features, nu=0.9)
    assert cost.shape == (3, 7, 5)
    assert cost.dtype == torch.float32
    assert not cost.any()

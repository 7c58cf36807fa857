"""The fixed price of unknown cells (``CostmapNetConfig.unknown_cost``): hand-computed values in
training and inference, its validation, the legacy default and the resume check."""

import math

import pytest
import torch

from riskmap.costmaps.checkpoint import load_checkpoint, save_checkpoint
from riskmap.costmaps.inference import InferenceEnsemble
from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
from riskmap.costmaps.unknown_prior import UNKNOWN_CHANNEL, unknown_offset
from riskmap.irl.trainer import TrainConfig, Trainer
from riskmap.mapping.features import FEATURE_NAMES
from riskmap.mppi import MPPIConfig

C = len(FEATURE_NAMES)
MEAN, STD = 0.75, math.sqrt(0.75 * 0.25)
"""Standardization of an unknown layer that is 1 in 3 of 4 cells: unknown -> (1 - 0.75) / 0.433
= +0.577, known -> -0.75 / 0.433 = -1.732."""


def _features(standardized: bool) -> torch.Tensor:
    """[1, C, 2, 2], all layers 0 but ``unknown``: cell (0, 0) known, the other three unknown."""
    f = torch.zeros(1, C, 2, 2, dtype=torch.float64)
    raw = torch.tensor([[0.0, 1.0], [1.0, 1.0]], dtype=torch.float64)
    f[0, UNKNOWN_CHANNEL] = (raw - MEAN) / STD if standardized else raw
    return f


def _linear(kind: str, unknown_cost: float) -> torch.nn.Module:
    """One member, weight 0, bias 0.1 (so its logit is 0.1 in every cell)."""
    config = CostmapNetConfig(kind=kind, members=1, novelty_scale=0.0, unknown_cost=unknown_cost)  # type: ignore[arg-type]
    net = build_costmap_net(config, C).double()
    with torch.no_grad():
        net.weight.zero_()
        net.bias.fill_(0.1)
    return net


@pytest.mark.parametrize("standardized", [False, True])
def test_unknown_cells_cost_the_offset_more_in_training_and_inference(standardized: bool) -> None:
    f = _features(standardized)
    expected = torch.tensor([[0.1, 0.6], [0.6, 0.6]], dtype=torch.float64)  # 0.1 + 0.5 unknown
    net = _linear("linear", 0.5)
    torch.testing.assert_close(net.raw(f)[0, 0], expected)
    torch.testing.assert_close(net.member(f, 0)[0], expected)
    # median anchor: the median of (0.1, 0.6, 0.6, 0.6) is 0.6, so known -0.5 and unknown 0
    anchored = torch.tensor([[-0.5, 0.0], [0.0, 0.0]], dtype=torch.float64)
    torch.testing.assert_close(net(f)[0, 0], anchored)
    torch.testing.assert_close(InferenceEnsemble(net)(f)[0, 0], anchored)
    # after the sigmoid: sigmoid(0.1) = 0.52498 in known, + 0.5 in unknown cells
    s = 1.0 / (1.0 + math.exp(-0.1))
    sig = torch.tensor([[s, s + 0.5], [s + 0.5, s + 0.5]], dtype=torch.float64)
    torch.testing.assert_close(_linear("linear_sigmoid", 0.5).raw(f)[0, 0], sig)


def test_zero_unknown_cost_changes_nothing() -> None:
    f = _features(True)
    net = _linear("linear", 0.0)
    torch.testing.assert_close(net.raw(f)[0, 0], torch.full((2, 2), 0.1, dtype=torch.float64))
    assert unknown_offset(f, 0.0).shape == (1, 1, 1)
    assert float(unknown_offset(f, 0.0).abs().sum()) == 0.0
    assert CostmapNetConfig().unknown_cost == 0.0
    assert CostmapNetConfig.from_dict({"kind": "linear"}).unknown_cost == 0.0  # older runs


def test_the_resnet_fast_path_adds_the_same_offset() -> None:
    torch.manual_seed(0)
    config = CostmapNetConfig(kind="resnet", members=2, novelty_scale=0.0, unknown_cost=1.9)
    net = build_costmap_net(config, C).eval()
    plain = build_costmap_net(CostmapNetConfig(kind="resnet", members=2, novelty_scale=0.0), C)
    plain.load_state_dict(net.state_dict())
    plain.eval()
    f = torch.randn(1, C, 6, 6)
    f[0, UNKNOWN_CHANNEL] = torch.where(torch.rand(6, 6) < 0.5, -1.0, 1.0)
    fast = InferenceEnsemble(net)
    assert fast.folded
    diff = net.raw(f) - plain.raw(f)  # [1, 2, 6, 6]
    unknown = (f[0, UNKNOWN_CHANNEL] > 0).float()
    torch.testing.assert_close(diff, 1.9 * unknown.expand(1, 2, 6, 6))
    torch.testing.assert_close(fast(f), net(f), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("value", [-0.1, math.nan, math.inf, True, "1"])
def test_a_bad_unknown_cost_is_refused(value: object) -> None:
    with pytest.raises(ValueError, match=r"unknown_cost must be a finite number >= 0 \[cost\]"):
        CostmapNetConfig(unknown_cost=value)  # type: ignore[arg-type]


def test_maps_without_the_unknown_layer_are_refused() -> None:
    config = CostmapNetConfig(kind="linear", members=1, unknown_cost=0.5)
    with pytest.raises(ValueError, match=r"unknown_cost > 0 .* in_channels=3"):
        build_costmap_net(config, 3)
    build_costmap_net(CostmapNetConfig(kind="linear", members=1), 3)  # off: any layers


def _train_config(unknown_cost: float) -> TrainConfig:
    model = CostmapNetConfig(kind="linear", members=2, unknown_cost=unknown_cost)
    mppi = MPPIConfig.irl().with_(num_samples=64, iterations=1)
    return TrainConfig(model=model, mppi=mppi, batch_size=2, validation_samples=2, epochs=1)


def test_a_resume_with_another_unknown_cost_names_the_field(tmp_path) -> None:
    saved = Trainer(_train_config(0.5), FEATURE_NAMES)
    save_checkpoint(saved.state_dict(), tmp_path / "ckpt.pt")
    other = Trainer(_train_config(1.0), FEATURE_NAMES)
    with pytest.raises(ValueError, match=r"model\.unknown_cost: saved 0\.5, now 1\.0"):
        other.load_state_dict(load_checkpoint(tmp_path / "ckpt.pt"), source="ckpt")
    same = Trainer(_train_config(0.5), FEATURE_NAMES)
    same.load_state_dict(load_checkpoint(tmp_path / "ckpt.pt"), source="ckpt")

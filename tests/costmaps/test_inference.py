"""The fast inference forward gives the network's own costmaps (to float32 rounding)."""

import pytest
import torch

from riskmap.costmaps.costmapper import LearnedCostmapper
from riskmap.costmaps.cvar import cvar
from riskmap.costmaps.inference import InferenceEnsemble
from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
from riskmap.data.normalization import NormalizationStats

TOL = {"rtol": 1e-5, "atol": 1e-5}
"""float32 rounding of a 3-convolution forward (the costs are of order 1)."""


def _trained_like(config: CostmapNetConfig, channels: int = 5) -> torch.nn.Module:
    """A network whose BatchNorms hold non-trivial statistics and affine weights (as after
    training), so folding them into the convolutions is actually exercised."""
    torch.manual_seed(0)
    net = build_costmap_net(config, in_channels=channels, prior_seed=3)
    generator = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for module in net.modules():
            if isinstance(module, torch.nn.BatchNorm2d):
                n = module.num_features
                module.running_mean.copy_(torch.randn(n, generator=generator))
                module.running_var.copy_(torch.rand(n, generator=generator) + 0.5)
                module.weight.copy_(torch.randn(n, generator=generator))
                module.bias.copy_(torch.randn(n, generator=generator))
    return net.eval()


@pytest.mark.parametrize("kind", ["resnet", "resnet_sigmoid"])
@pytest.mark.parametrize("prior_scale", [0.0, 1.0])
@pytest.mark.parametrize("anchor", ["median", "reference", "none"])
def test_folded_forward_equals_the_network(kind: str, prior_scale: float, anchor: str) -> None:
    config = CostmapNetConfig(
        kind=kind, members=4, hidden=3, prior_scale=prior_scale, anchor=anchor
    )  # type: ignore[arg-type]
    net = _trained_like(config)
    fast = InferenceEnsemble(net)
    assert fast.folded
    features = torch.randn(2, 5, 17, 13)
    with torch.no_grad():
        expected = net(features)
    got = fast(features)
    assert got.shape == (2, 4, 17, 13)
    torch.testing.assert_close(got, expected, **TOL)
    assert not torch.equal(got[:, 0], got[:, 1])


@pytest.mark.parametrize(("kind", "layout"), [("linear", "independent"), ("resnet", "shared")])
def test_other_networks_run_themselves(kind: str, layout: str) -> None:
    net = _trained_like(CostmapNetConfig(kind=kind, members=3, hidden=2, layout=layout))  # type: ignore[arg-type]
    fast = InferenceEnsemble(net)
    assert not fast.folded
    features = torch.randn(1, 5, 9, 9)
    with torch.no_grad():
        torch.testing.assert_close(fast(features), net(features), rtol=0, atol=0)


def test_weights_changed_in_place_are_folded_again() -> None:
    net = _trained_like(CostmapNetConfig(members=2, hidden=2))
    fast = InferenceEnsemble(net)
    features = torch.randn(1, 5, 8, 8)
    before = fast(features)
    with torch.no_grad():
        net.conv2.weight.mul_(3.0)
        net.norm1.running_var.add_(1.0)
        expected = net(features)
    assert not torch.allclose(expected, before)
    torch.testing.assert_close(fast(features), expected, **TOL)


@pytest.mark.parametrize("nu", [-0.5, 0.0, 0.9])
def test_learned_costmapper_gives_the_network_cvar(nu: float) -> None:
    net = _trained_like(CostmapNetConfig(kind="resnet_sigmoid", members=4, hidden=3))
    stats = NormalizationStats(
        feature_names=tuple(f"f{c}" for c in range(5)), mean=(0.1,) * 5, std=(2.0,) * 5
    )
    mapper = LearnedCostmapper(net, stats, name="resnet_sigmoid")
    raw = 3.0 * torch.randn(2, 5, 12, 10)
    with torch.no_grad():
        members = net(stats.apply(raw))
    expected = torch.stack([torch.as_tensor(cvar(m, nu)) for m in members])
    torch.testing.assert_close(mapper.costmap(raw, nu), expected, **TOL)


@pytest.mark.parametrize("tile", [4, 7, 16])
def test_tiles_give_the_whole_map(tile: int) -> None:
    """Tiles with a halo of the receptive radius: the same costmaps as one pass (and as the
    network), whatever the tile side, edges and remainders included; the median anchor is the
    whole map's."""
    net = _trained_like(CostmapNetConfig(kind="resnet_sigmoid", members=3, hidden=2))
    features = torch.randn(2, 5, 19, 13)
    whole = InferenceEnsemble(net)(features)
    tiled = InferenceEnsemble(net, tile_cells=tile)(features)
    torch.testing.assert_close(tiled, whole, **TOL)
    with torch.no_grad():
        torch.testing.assert_close(tiled, net(features), **TOL)


@pytest.mark.parametrize("tile", [0, -3, 2.5, True])
def test_tile_side_must_be_a_positive_integer(tile: object) -> None:
    net = _trained_like(CostmapNetConfig(members=2, hidden=2))
    with pytest.raises(ValueError, match="tile_cells must be an integer >= 1"):
        InferenceEnsemble(net, tile_cells=tile)  # type: ignore[arg-type]

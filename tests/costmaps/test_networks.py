"""Costmap ensembles: shapes, one member equals its slice of the ensemble, members differ."""

import pytest
import torch

from riskmap.costmaps.networks import KINDS, CostmapNetConfig, build_costmap_net


@pytest.mark.parametrize("kind", KINDS)
def test_member_forward_equals_its_slice_of_the_ensemble(kind: str) -> None:
    torch.manual_seed(0)
    net = build_costmap_net(CostmapNetConfig(kind=kind, members=4, hidden=3), in_channels=5)
    net.eval()
    features = torch.randn(2, 5, 11, 13)
    with torch.no_grad():
        every = net(features)
        assert every.shape == (2, 4, 11, 13)
        for e in range(4):
            torch.testing.assert_close(net.member(features, e), every[:, e], rtol=1e-5, atol=1e-5)
    if kind.endswith("sigmoid"):
        assert torch.all((every > 0) & (every < 1))
    assert not torch.allclose(every[:, 0], every[:, 1]), "members must start out different"


def test_member_gradients_touch_only_that_member() -> None:
    torch.manual_seed(0)
    net = build_costmap_net(CostmapNetConfig(kind="resnet", members=3, hidden=2), in_channels=4)
    net.member(torch.randn(1, 4, 8, 8), 1).sum().backward()
    grad = net.head.weight.grad
    assert grad is not None
    assert torch.all(grad[0] == 0) and torch.all(grad[2] == 0) and torch.any(grad[1] != 0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "mlp"}, "unknown costmap model 'mlp'; valid: linear"),
        ({"members": 0}, "members"),
        ({"dropout": 1.0}, "dropout"),
    ],
)
def test_bad_configs_are_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CostmapNetConfig(**kwargs)

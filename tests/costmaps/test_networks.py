"""Costmap ensembles: shapes, one member equals its slice of the ensemble, members differ, levels
are anchored before fusion, the randomized prior is fixed."""

import pytest
import torch

from riskmap.costmaps.cvar import cvar
from riskmap.costmaps.networks import KINDS, CostmapNetConfig, build_costmap_net

CASES = [(kind, "independent", 0.0) for kind in KINDS] + [
    ("resnet", "shared", 0.0),
    ("resnet_sigmoid", "independent", 1.5),
    ("linear", "independent", 2.0),
    ("resnet", "shared", 1.0),
]


@pytest.mark.parametrize(("kind", "layout", "prior_scale"), CASES)
def test_member_forward_equals_its_slice_of_the_ensemble(
    kind: str, layout: str, prior_scale: float
) -> None:
    torch.manual_seed(0)
    config = CostmapNetConfig(
        kind=kind,
        members=4,
        hidden=3,
        layout=layout,
        prior_scale=prior_scale,  # type: ignore[arg-type]
    )
    net = build_costmap_net(config, in_channels=5)
    net.eval()
    features = torch.randn(2, 5, 11, 13)
    with torch.no_grad():
        every = net.raw(features)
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


@pytest.mark.parametrize("anchor", ["median", "reference"])
@pytest.mark.parametrize("kind", ["linear", "resnet_sigmoid"])
def test_a_constant_on_one_member_leaves_the_fused_costmap_unchanged(
    kind: str, anchor: str
) -> None:
    torch.manual_seed(0)
    config = CostmapNetConfig(kind=kind, members=3, hidden=2, anchor=anchor, prior_scale=0.0)  # type: ignore[arg-type]
    net = build_costmap_net(config, in_channels=2).eval()
    features = torch.randn(1, 2, 9, 9)
    with torch.no_grad():
        before = cvar(net(features)[0], 0.0)
        if kind == "linear":
            net.bias[1] += 5.0  # member 1's level: a constant on its output
        else:  # a constant after the sigmoid: add it where the sigmoid's output leaves
            raw = net.raw
            net.raw = lambda f: raw(f) + torch.tensor([0.0, 5.0, 0.0])[None, :, None, None]  # type: ignore[method-assign]
        after = cvar(net(features)[0], 0.0)
        raw_fused = cvar(net.raw(features)[0], 0.0)
    torch.testing.assert_close(after, before, rtol=0, atol=1e-5)
    assert float((raw_fused - before).abs().min()) > 1.0  # unanchored, it moved by 5 / 3


def test_the_median_anchor_on_a_hand_made_map() -> None:
    net = build_costmap_net(
        CostmapNetConfig(kind="linear", members=2, anchor="median", prior_scale=0.0), in_channels=1
    )
    with torch.no_grad():
        net.weight[:] = torch.tensor([[1.0], [2.0]])
        net.bias[:] = torch.tensor([10.0, -3.0])
    features = torch.tensor([0.0, 1.0, 2.0, 5.0, 9.0]).reshape(1, 1, 1, 5)
    # member 0: 10, 11, 12, 15, 19 (median 12); member 1: -3, -1, 1, 7, 15 (median 1)
    expected = torch.tensor([[-2.0, -1.0, 0.0, 3.0, 7.0], [-4.0, -2.0, 0.0, 6.0, 14.0]])
    torch.testing.assert_close(net(features)[0, :, 0], expected)
    torch.testing.assert_close(cvar(net(features)[0, :, 0], 0.0), (expected[0] + expected[1]) / 2)


def test_the_prior_is_fixed_and_seeded() -> None:
    config = CostmapNetConfig(kind="resnet", members=2, hidden=2, prior_scale=1.0)
    a = build_costmap_net(config, in_channels=3, prior_seed=4)
    b = build_costmap_net(config, in_channels=3, prior_seed=4)
    c = build_costmap_net(config, in_channels=3, prior_seed=5)
    assert a.prior is not None and b.prior is not None and c.prior is not None
    torch.testing.assert_close(a.prior.stem.weight, b.prior.stem.weight)
    assert not torch.allclose(a.prior.stem.weight, c.prior.stem.weight)
    assert all(not p.requires_grad for p in a.prior.parameters())
    a.train()
    assert not a.prior.training
    a.member(torch.randn(2, 3, 8, 8), 0).sum().backward()
    assert all(p.grad is None for p in a.prior.parameters())
    assert "prior.stem.weight" in a.state_dict() and "prior.stem.weight" not in a.member_blocks()


def test_old_checkpoints_read_with_the_options_they_were_trained_with() -> None:
    old = {"kind": "linear", "members": 3, "hidden": 8, "dropout": 0.2}
    config = CostmapNetConfig.from_dict(old)
    assert (config.anchor, config.prior_scale, config.bootstrap) == ("none", 0.0, 1.0)
    assert not config.per_member_optimizer
    with pytest.raises(ValueError, match="unknown fields"):
        CostmapNetConfig.from_dict({**old, "width": 3})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "mlp"}, "unknown costmap model 'mlp'; valid: linear"),
        ({"members": 0}, "members"),
        ({"dropout": 1.0}, "dropout"),
        ({"prior_scale": -0.1}, "prior_scale must be a finite number >= 0, got -0.1"),
        ({"bootstrap": 0.0}, r"bootstrap .* must be in \(0, 1\], got 0.0"),
        ({"bootstrap": 1.5}, "bootstrap"),
        ({"anchor": "mean"}, "anchor must be one of none, median, reference"),
        ({"layout": "tied"}, "layout"),
        ({"kind": "linear", "layout": "shared"}, "layout 'shared'"),
    ],
)
def test_bad_configs_are_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CostmapNetConfig(**kwargs)


def test_the_default_ensemble_is_the_measured_one_without_a_prior() -> None:
    """README "Ensembles and uncertainty": priors did not help there and double the forward
    pass, so the default builds none; half bootstrap, per-member Adam, median anchor."""
    config = CostmapNetConfig()
    assert (config.prior_scale, config.bootstrap, config.per_member_optimizer) == (0.0, 0.5, True)
    assert config.anchor == "median"
    assert build_costmap_net(config, in_channels=12).prior is None
    assert build_costmap_net(CostmapNetConfig(prior_scale=1.0), in_channels=12).prior is not None

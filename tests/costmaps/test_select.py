"""The compiled order statistics give torch's values bit for bit: CVaR's tail and the median."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from riskmap.costmaps import select
from riskmap.costmaps.cvar import cvar, tail_weights
from riskmap.costmaps.inference import InferenceEnsemble
from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net


def _members(
    seed: int, E: int = 16, nx: int = 23, ny: int = 19, ties: bool = False
) -> torch.Tensor:
    """[E, nx, ny] channels-last members (the drive's layout); ties: integer costs, many equal."""
    g = torch.Generator().manual_seed(seed)
    x = (
        torch.randint(0, 4, (1, E, nx, ny), generator=g).float()
        if ties
        else torch.randn((1, E, nx, ny), generator=g)
    )
    return x.contiguous(memory_format=torch.channels_last)[0]


def _torch_tail(x: torch.Tensor, k: int, largest: bool) -> torch.Tensor:
    """The path cvar took before: torch.topk into zeros (torch.sort for k = E)."""
    E = x.shape[0]
    if k == E:
        return torch.sort(x, dim=0).values
    out = torch.zeros_like(x)
    if largest:
        out[E - k :] = torch.topk(x, k, dim=0, largest=True).values.flip(0)
    else:
        out[:k] = torch.topk(x, k, dim=0, largest=False).values
    return out


def test_a_hand_computed_tail() -> None:
    x = torch.tensor([[3.0], [1.0], [2.0], [5.0]])[:, :, None]  # [E 4, 1, 1]
    top = select.tail_sorted(x, 2, largest=True)[:, 0, 0].tolist()
    low = select.tail_sorted(x, 3, largest=False)[:, 0, 0].tolist()
    assert top == [0.0, 0.0, 3.0, 5.0] and low == [1.0, 2.0, 3.0, 0.0]
    assert select.tail_sorted(x, 4, largest=False)[:, 0, 0].tolist() == [1.0, 2.0, 3.0, 5.0]


@pytest.mark.parametrize("ties", [False, True])
@pytest.mark.parametrize("layout", ["channels_last", "contiguous", "flat"])
@pytest.mark.parametrize("k", [1, 2, 5, 15, 16])
@pytest.mark.parametrize("largest", [True, False])
def test_tail_equals_torch_topk_in_values_and_strides(
    ties: bool, layout: str, k: int, largest: bool
) -> None:
    x = _members(k, ties=ties)
    if layout == "contiguous":
        x = x.contiguous()
    elif layout == "flat":
        x = x.contiguous().reshape(16, -1)
    old, new = _torch_tail(x, k, largest), select.tail_sorted(x, k, largest)
    assert torch.equal(old, new) and old.stride() == new.stride()


@pytest.mark.parametrize("nu", [-1.0, -0.9, -0.3, 0.0, 0.5, 0.9, 1.0])
def test_cvar_is_the_old_topk_cvar_bit_for_bit(nu: float) -> None:
    x = _members(3)
    w = tail_weights(16, nu)
    nonzero = np.flatnonzero(w)
    old = torch.tensordot(
        torch.as_tensor(w, dtype=x.dtype), _torch_tail(x, len(nonzero), nonzero[0] > 0), dims=1
    )
    assert torch.equal(cvar(x, nu), old)


@pytest.mark.parametrize("shape", [(1, 16, 23, 19), (2, 3, 10, 10), (1, 1, 1, 1), (1, 2, 4, 1)])
@pytest.mark.parametrize("ties", [False, True])
def test_lower_medians_equal_torch_median(shape: tuple, ties: bool) -> None:
    g = torch.Generator().manual_seed(sum(shape))
    x = torch.randint(0, 3, shape, generator=g).float() if ties else torch.randn(shape, generator=g)
    for values in (x, x.contiguous(memory_format=torch.channels_last), x.double()):
        old = values.flatten(2).median(dim=2).values
        assert torch.equal(select.lower_medians(values), old)


def test_lower_median_of_four_is_the_second_smallest() -> None:
    x = torch.tensor([4.0, -1.0, 7.0, 2.0]).reshape(1, 1, 2, 2)
    assert select.lower_medians(x).tolist() == [[2.0]]


def test_the_inference_anchor_is_the_networks_bit_for_bit() -> None:
    torch.manual_seed(0)
    model = CostmapNetConfig(kind="resnet_sigmoid", members=4, hidden=8, anchor="median")
    net = build_costmap_net(model, in_channels=12).eval()
    fast = InferenceEnsemble(net)
    raw = torch.rand((1, 4, 30, 30)).contiguous(memory_format=torch.channels_last)
    old, new = net.anchored(raw), fast._anchored(raw)
    assert torch.equal(old, new) and old.stride() == new.stride()


def test_gradients_and_bad_k_keep_to_torch() -> None:
    x = _members(0).clone().requires_grad_(True)
    assert not select.can_select(x)  # cvar sorts with torch where a gradient flows
    assert select.can_select(x.detach())
    with pytest.raises(ValueError, match="k must be in"):
        select.tail_sorted(x.detach(), 0, largest=True)
    with pytest.raises(ValueError, match="values must be"):
        select.lower_medians(torch.zeros((2, 3)))

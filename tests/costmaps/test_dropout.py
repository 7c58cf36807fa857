"""``costmaps.dropout.dropout`` is ``F.dropout`` bitwise: masks, outputs, gradients, the
generator's later draws, and the networks a training run ends with."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from riskmap.costmaps import networks
from riskmap.costmaps.dropout import dropout


def _run(fn, x: torch.Tensor, p: float, seed: int):
    """fn's output and input gradient, then the generator's next draws (a float64 normal pair
    drawn before leaves one cached) and its state."""
    torch.manual_seed(seed)
    torch.randn(3, dtype=torch.float64)  # a cached normal sample rides through the state
    x = x.detach().requires_grad_(True)
    out = fn(x, p, True)
    (grad,) = torch.autograd.grad((out * 3.0).sum(), x)
    later = (torch.randn(5, dtype=torch.float64), torch.rand(4), torch.randn(20))
    return out, grad, later, torch.get_rng_state()


@pytest.mark.parametrize("size", [1, 311, 312, 313, 624, 1000, 8 * 40 * 40])
@pytest.mark.parametrize("p", [0.2, 0.5])
def test_the_masks_outputs_gradients_and_later_draws_are_torchs(size: int, p: float) -> None:
    """Sizes across the twister's 624-word blocks (two words an element)."""
    x = torch.linspace(-2.0, 3.0, size)
    for seed in (0, 11):
        ours, theirs = _run(dropout, x, p, seed), _run(F.dropout, x, p, seed)
        assert torch.equal(ours[0], theirs[0]) and torch.equal(ours[1], theirs[1])
        assert all(torch.equal(a, b) for a, b in zip(ours[2], theirs[2], strict=True))
        assert torch.equal(ours[3], theirs[3])
    kept = (dropout(torch.ones(size), p, True) != 0).float().mean()
    if size >= 1000:
        assert abs(float(kept) - (1.0 - p)) < 0.05  # a Bernoulli(1 - p) mask, scaled 1 / (1 - p)


def test_the_cases_it_does_not_draw_are_torchs_too() -> None:
    """Eval mode, p = 0, float64 and non-contiguous inputs go to ``F.dropout``."""
    x = torch.randn(2, 3, 5, 7)
    assert torch.equal(dropout(x, 0.2, False), x)
    assert torch.equal(dropout(x, 0.0, True), x)
    for case in (x.double(), x.transpose(2, 3)):
        ours, theirs = _run(dropout, case, 0.2, 3), _run(F.dropout, case, 0.2, 3)
        assert torch.equal(ours[0], theirs[0]) and torch.equal(ours[3], theirs[3])


def test_a_resnet_trains_the_same_networks_as_with_torchs_dropout(monkeypatch) -> None:
    """Two epochs of resnet training (dropout 0.2 in every member's forward) with the fast
    dropout and with ``F.dropout``: bitwise the same weights and BatchNorm statistics."""
    from riskmap.costmaps.networks import CostmapNetConfig
    from riskmap.irl.trainer import Trainer
    from tests.irl.test_trainer import NAMES, _config, _dataset

    config = _config(model=CostmapNetConfig(kind="resnet_sigmoid", members=2, hidden=2), epochs=2)
    data = _dataset()
    fast = Trainer(config, NAMES)
    for _ in range(2):
        fast.train_epoch(data)
    monkeypatch.setattr(networks, "dropout", F.dropout)
    slow = Trainer(config, NAMES)
    for _ in range(2):
        slow.train_epoch(data)
    for name, value in fast.net.state_dict().items():
        assert torch.equal(value, slow.net.state_dict()[name]), name

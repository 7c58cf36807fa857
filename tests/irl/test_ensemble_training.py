"""Ensemble options in training: per-member Adam, a bootstrap fixed for the run, options checked
on resume, and members trained on disjoint data that disagree where neither saw data."""

import dataclasses

import numpy as np
import pytest
import torch

from riskmap.costmaps.checkpoint import load_checkpoint, save_checkpoint
from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
from riskmap.irl.optim import MemberAdam
from riskmap.irl.trainer import StepMetrics, TrainConfig, Trainer, draw_bootstrap
from riskmap.mppi import MPPIConfig
from tests.irl.test_trainer import NAMES, _toy_sample


def _config(**model) -> TrainConfig:
    return TrainConfig(
        model=CostmapNetConfig(kind="linear", members=3, **model),
        mppi=MPPIConfig.irl().with_(num_samples=256, iterations=3),
        batch_size=2,
        learning_rate=0.3,
        validation_samples=4,
        epochs=6,
    )


@pytest.mark.parametrize("layout", ["independent", "shared"])
def test_member_adam_equals_torch_adam_when_every_member_steps(layout: str) -> None:
    torch.manual_seed(0)
    config = CostmapNetConfig(
        kind="resnet",
        members=2,
        hidden=2,
        dropout=0.0,
        prior_scale=0.0,
        layout=layout,  # type: ignore[arg-type]
    )
    ours, theirs = build_costmap_net(config, 3), build_costmap_net(config, 3)
    theirs.load_state_dict(ours.state_dict())
    adam, reference = MemberAdam(ours, lr=0.01), torch.optim.Adam(theirs.parameters(), lr=0.01)
    for step in range(3):
        x = torch.randn(2, 3, 6, 6, generator=torch.Generator().manual_seed(step))
        for net, opt in ((ours, adam), (theirs, reference)):
            opt.zero_grad()
            (net.raw(x) ** 2).sum().backward()
        adam.step([0, 1])
        reference.step()
    for (name, a), b in zip(ours.named_parameters(), theirs.parameters(), strict=True):
        if name in ("conv1.bias", "conv2.bias"):  # before a BatchNorm: gradient ~1e-7, noise
            continue
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_member_adam_moves_only_the_members_of_the_step() -> None:
    torch.manual_seed(0)
    net = build_costmap_net(CostmapNetConfig(kind="linear", members=3, prior_scale=0.0), 2)
    adam = MemberAdam(net, lr=0.1)
    x = torch.randn(1, 2, 4, 4)
    adam.zero_grad()
    net.member(x, 1).sum().backward()
    adam.step([1])  # member 1 moves
    before = net.weight.detach().clone()
    adam.zero_grad()
    net.member(x, 2).sum().backward()
    adam.step([2])  # member 1 has momentum, but it was not drawn: it must not move
    after = net.weight.detach()
    torch.testing.assert_close(after[[0, 1]], before[[0, 1]], rtol=0, atol=0)
    assert torch.any(after[2] != before[2])
    assert adam.state["weight"]["step"].tolist() == [0.0, 1.0, 1.0]
    with pytest.raises(ValueError, match="member 3"):
        adam.step([3])


def test_the_bootstrap_is_fixed_across_epochs_and_a_resume(tmp_path) -> None:
    drawn: list[list[tuple[int, int]]] = []

    def recorder(trainer: Trainer):
        def step(batch, members, mppi_seed):
            drawn[-1].extend((int(s["index"]), int(e)) for s, e in zip(batch, members, strict=True))
            return StepMetrics(0.0, 0.0, 0.0, len(batch))

        trainer.train_step = step  # type: ignore[method-assign]
        return trainer

    samples = [{"index": i} for i in range(20)]
    config = _config(bootstrap=0.4, novelty_scale=0.0)  # featureless samples: nothing to fit
    straight = recorder(Trainer(config, NAMES))
    for _ in range(4):
        drawn.append([])
        straight.train_epoch(samples)  # type: ignore[arg-type]
    mask = straight.bootstrap
    assert mask is not None and mask.shape == (20, 3) and mask.any(axis=1).all()
    assert 0.2 < mask.mean() < 0.7 and not mask.all()
    np.testing.assert_array_equal(mask, draw_bootstrap(20, 3, 0.4, seed=config.seed))
    assert all(mask[i, e] for epoch in drawn for i, e in epoch), "only owners train a sample"
    uninterrupted = [list(epoch) for epoch in drawn]

    drawn.clear()
    first = recorder(Trainer(config, NAMES))
    for _ in range(2):
        drawn.append([])
        first.train_epoch(samples)  # type: ignore[arg-type]
    save_checkpoint(first.state_dict(), tmp_path / "ckpt.pt")
    resumed = recorder(Trainer(config, NAMES))
    resumed.load_state_dict(load_checkpoint(tmp_path / "ckpt.pt"))
    assert resumed.bootstrap is not None
    np.testing.assert_array_equal(resumed.bootstrap, mask)
    for _ in range(2):
        drawn.append([])
        resumed.train_epoch(samples)  # type: ignore[arg-type]
    assert drawn == uninterrupted
    with pytest.raises(ValueError, match=r"bootstrap covers 20 training samples.*has 19"):
        resumed.train_epoch(samples[:19])  # type: ignore[arg-type]


def test_a_resume_with_other_ensemble_options_names_the_field(tmp_path) -> None:
    saved = Trainer(_config(prior_scale=1.0), NAMES)
    save_checkpoint(saved.state_dict(), tmp_path / "ckpt.pt")
    other = Trainer(_config(prior_scale=2.0), NAMES)
    with pytest.raises(ValueError, match=r"model\.prior_scale: saved 1\.0, now 2\.0"):
        other.load_state_dict(load_checkpoint(tmp_path / "ckpt.pt"), source="ckpt")
    other = Trainer(_config(prior_scale=1.0, bootstrap=0.25, layout="independent"), NAMES)
    with pytest.raises(ValueError, match=r"model\.bootstrap: saved 0\.5, now 0\.25"):
        other.load_state_dict(load_checkpoint(tmp_path / "ckpt.pt"), source="ckpt")
    other = Trainer(_config(prior_scale=1.0, novelty_window=5), NAMES)
    with pytest.raises(ValueError, match=r"model\.novelty_window: saved 3, now 5"):
        other.load_state_dict(load_checkpoint(tmp_path / "ckpt.pt"), source="ckpt")
    other = Trainer(_config(prior_scale=1.0, novelty_centroids=256), NAMES)  # the old default
    with pytest.raises(ValueError, match=r"model\.novelty_centroids: saved 1024, now 256"):
        other.load_state_dict(load_checkpoint(tmp_path / "ckpt.pt"), source="ckpt")


def _novel_world() -> list[dict]:
    """The toy trail samples with a fourth layer, rubble, that is 0 everywhere in training."""
    out = []
    for i, a in enumerate([4.0, -4.0, 5.0, -5.0, 3.0, -3.0]):
        sample = _toy_sample(a, (10.0 * i, -5.0 * i))
        zeros = torch.zeros_like(sample["features"][:1])
        sample["features"] = torch.cat([sample["features"], zeros])
        out.append(sample)
    return out


@pytest.mark.parametrize("seed", range(5))
def test_members_on_disjoint_data_disagree_more_where_neither_saw_data(seed: int) -> None:
    """Two linear_sigmoid members with priors, each trained on its own half of the toy trail
    samples (a disjoint fixed bootstrap), then asked about a trail cell (a value both halves
    hold) and a rubble-only cell (rubble 1, every other layer 0 but the constant: a value neither
    saw). The data drives the trail's and the grass's logits to the sigmoid's ends in every
    member (gaps of 7-9 logits after these steps), so both members put the trail at the same
    cost below the grass; no gradient reaches the rubble weight and the constant's weight gets
    next to none (both visitations sum to 1), so the rubble cell keeps each member's random
    initial and prior logit, mid-sigmoid. Holds at every seed 0-9 with unseen/seen >= 3.5
    (without priors at 9 of 10, with half the unseen disagreement)."""
    names = (*NAMES, "rubble")
    data = _novel_world()
    config = dataclasses.replace(
        _config(),
        model=CostmapNetConfig(
            kind="linear_sigmoid", members=2, prior_scale=1.0, bootstrap=0.5, anchor="median"
        ),
        mppi=MPPIConfig.irl().with_(num_samples=64, iterations=2),
        seed=seed,
    )
    trainer = Trainer(config, names)
    trainer.set_bootstrap(np.array([[True, False]] * 3 + [[False, True]] * 3))  # disjoint halves
    for _ in range(config.epochs):
        trainer.train_epoch(data)
    # A query map: grass (the median), a trail stripe (both saw it), a rubble patch (neither).
    trail, grass, one, rubble = (torch.zeros(12, 12) for _ in range(4))
    grass[:] = 1.0
    one[:] = 1.0
    trail[:, 5] = 1.0
    grass[:, 5] = 0.0
    rubble[8:, 8:] = 1.0
    grass[8:, 8:] = 0.0
    features = torch.stack([trail, grass, one, rubble])[None]  # [1, 4, 12, 12]
    trainer.net.eval()
    with torch.no_grad():
        members = trainer.net(features)[0]  # [2, 12, 12], anchored
    seen = float((members[0, 0, 5] - members[1, 0, 5]).abs())
    unseen = float((members[0, 10, 10] - members[1, 10, 10]).abs())
    assert unseen > 2.0 * seen, (unseen, seen)

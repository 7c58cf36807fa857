"""Training on a toy dataset: the learner improves, resume is exact, bad checkpoints are refused."""

import math

import numpy as np
import pytest
import torch

from riskmap.costmaps.checkpoint import load_checkpoint, save_checkpoint
from riskmap.costmaps.networks import CostmapNetConfig
from riskmap.grid import GridSpec
from riskmap.irl.trainer import TrainConfig, Trainer
from riskmap.mppi import MPPIConfig

NAMES = ("trail", "grass", "one")
T = 75


def _toy_sample(amplitude: float, offset: tuple[float, float]) -> dict:
    """A trail (cheap) that bends around a patch of grass; the expert follows the trail, the
    straight line from its start to its goal crosses the grass."""
    grid = GridSpec.centered(center=offset, size_m=(40.0, 40.0), resolution=0.5)
    centres = grid.cell_centers() - np.asarray(offset)
    x = np.linspace(-15.0, 15.0, 400)
    arc = np.column_stack([x, amplitude * np.exp(-((x / 9.0) ** 2))])
    gap = np.min(np.linalg.norm(centres[:, :, None, :] - arc[None, None], axis=-1), axis=-1)
    trail = (gap < 1.5).astype(np.float32)
    features = np.stack([trail, 1.0 - trail, np.ones_like(trail)])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(arc, axis=0), axis=1))])
    at = np.linspace(0.0, s[-1], T)
    xy = np.column_stack([np.interp(at, s, arc[:, 0]), np.interp(at, s, arc[:, 1])])
    heading = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]))
    speed = s[-1] / (T * 0.1)
    expert = np.column_stack([xy + np.asarray(offset), heading, np.full(T, speed), np.zeros(T)])
    return {
        "features": torch.from_numpy(features),
        "expert": torch.from_numpy(expert),
        "grid": grid,
    }


def _dataset() -> list[dict]:
    return [_toy_sample(a, (10.0 * i, -5.0 * i)) for i, a in enumerate([4.0, -4.0, 5.0, -5.0])]


def _config(**changes) -> TrainConfig:
    base = TrainConfig(
        model=CostmapNetConfig(kind="linear", members=2),
        mppi=MPPIConfig.irl().with_(num_samples=256, iterations=3),
        batch_size=2,
        learning_rate=0.3,
        validation_samples=4,
        epochs=6,
    )
    return TrainConfig(**{**base.__dict__, **changes})


def test_training_lowers_the_learner_mhd() -> None:
    data = _dataset()
    trainer = Trainer(_config(), NAMES)
    before = trainer.validation_mhd(data)
    for _ in range(trainer.config.epochs):
        metrics = trainer.train_epoch(data)
    after = trainer.validation_mhd(data)
    assert math.isfinite(before) and after < before, (before, after)
    assert all(0.0 <= m.mismatch <= 1.0 for m in metrics)
    # The learned cost ranks trail below grass.
    weight = trainer.net.weight.detach()
    assert torch.all(weight[:, 0] < weight[:, 1])


def test_resume_equals_an_uninterrupted_run(tmp_path) -> None:
    data = _dataset()
    straight = Trainer(_config(), NAMES)
    for _ in range(2):
        straight.train_epoch(data)
    first = Trainer(_config(), NAMES)
    first.train_epoch(data)
    save_checkpoint(first.state_dict(), tmp_path / "epoch-1.pt")
    resumed = Trainer(_config(), NAMES)
    resumed.load_state_dict(load_checkpoint(tmp_path / "epoch-1.pt"))
    resumed.train_epoch(data)
    for a, b in zip(
        straight.net.state_dict().values(), resumed.net.state_dict().values(), strict=True
    ):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_mismatched_and_corrupt_checkpoints_are_refused(tmp_path) -> None:
    trainer = Trainer(_config(), NAMES)
    path = tmp_path / "ckpt.pt"
    save_checkpoint(trainer.state_dict(), path)
    other = Trainer(_config(), ("a", "b", "c", "d"))
    with pytest.raises(ValueError, match=r"trained on features \['trail', 'grass', 'one'\] \(3\)"):
        other.load_state_dict(load_checkpoint(path), source=str(path))
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ValueError, match="corrupt"):
        load_checkpoint(path)
    with pytest.raises(ValueError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


def test_value_iteration_baseline_trains_the_same_networks() -> None:
    data = _dataset()
    trainer = Trainer(_config(algo="vi", vi_iterations=90), NAMES)
    for _ in range(2):
        metrics = trainer.train_epoch(data)
    assert all(math.isnan(m.ess) and 0.0 <= m.mismatch <= 1.0 for m in metrics)
    weight = trainer.net.weight.detach()
    assert torch.all(weight[:, 0] < weight[:, 1]), "the trail must end up cheaper than the grass"


def test_an_epoch_of_fewer_samples_trains_the_first_of_its_seeded_order() -> None:
    data = _dataset()  # 4 samples, batches of 2
    few = Trainer(_config(samples_per_epoch=2), NAMES)
    metrics = few.train_epoch(data)
    assert [m.samples for m in metrics] == [2]  # one batch, not two
    full = Trainer(_config(), NAMES).train_epoch(data)
    assert [m.samples for m in full] == [2, 2]
    assert metrics[0].mismatch == full[0].mismatch  # the same samples, members and noise
    assert few.epoch == 1
    with pytest.raises(ValueError, match="samples_per_epoch must be >= 1, got 0"):
        TrainConfig(samples_per_epoch=0)


def test_unknown_algo_is_refused() -> None:
    with pytest.raises(ValueError, match="algo must be 'mppi' or 'vi'"):
        TrainConfig(algo="a-star")


def test_cached_novelty_scores_train_the_same_networks() -> None:
    """Two epochs with the novelty cache (the second epoch's scores all hits) and without it
    (``max_maps=0``: every map scored afresh) give bitwise the same networks."""
    from riskmap.costmaps.novelty import NoveltyCache

    data = _dataset()
    cached, fresh = Trainer(_config(), NAMES), Trainer(_config(), NAMES)
    fresh.novelty_cache = NoveltyCache(max_maps=0)
    assert cached.net.novelty is not None  # the default model has the novelty prior
    for _ in range(2):
        cached.train_epoch(data)
        fresh.train_epoch(data)
    assert len(cached.novelty_cache) == len(data) and len(fresh.novelty_cache) == 0
    for name, value in cached.net.state_dict().items():
        assert torch.equal(value, fresh.net.state_dict()[name]), name


@pytest.mark.parametrize("level", [-3.0, 2.0])
def test_per_metre_training_ignores_a_members_level(level: float) -> None:
    """Per metre a constant added to a map is a price of length (a negative one rewards driving
    long) that no MaxEnt gradient trains; the trainer solves floored maps, so shifting the members'
    biases by ``level`` changes neither the step's mismatch nor the terrain weights' update (the
    constant "one" channel is a level too: its gradient is rounding, which Adam scales up)."""
    data = _dataset()[:2]
    config = _config(mppi=_config().mppi.with_(cost_per_metre=True))
    runs = []
    for shift in (0.0, level):
        trainer = Trainer(config, NAMES)
        with torch.no_grad():
            trainer.net.bias += shift
        metrics = trainer.train_step(data, np.array([0, 0]), mppi_seed=3)
        runs.append((metrics.mismatch, trainer.net.weight.detach()[:, :2].clone()))
    assert runs[0][0] == pytest.approx(runs[1][0], abs=1e-4)
    torch.testing.assert_close(runs[0][1], runs[1][1], atol=1e-4, rtol=0.0)

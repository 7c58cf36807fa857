"""A dataset as shards (``riskmap.data.shards``): several folders read as one, exactly like one
folder holding all their samples; shards that disagree are refused, naming the field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from riskmap.data import DrivingDataset
from riskmap.data.format import NORMALIZATION_FILE
from riskmap.data.normalization import NormalizationStats
from tests.data._synthetic import SETTINGS, make_sample, open_writer


def write_shard(root: Path, indices: range, split: str = "train", **overrides: object) -> Path:
    writer = open_writer(root, split, **overrides)
    for i in indices:
        writer.write(*make_sample(i))
    if split == "train" and len(indices):
        writer.finalize()
    return root


@pytest.fixture
def shards(tmp_path: Path) -> tuple[Path, Path, Path]:
    """Shards a (samples 0-2) and b (3-4), and one folder holding all five."""
    a = write_shard(tmp_path / "a", range(3))
    b = write_shard(tmp_path / "b", range(3, 5), settings=SETTINGS | {"seed": 7})
    whole = write_shard(tmp_path / "whole", range(5))
    return a, b, whole


def test_shards_read_like_one_folder_holding_their_samples(
    shards: tuple[Path, Path, Path],
) -> None:
    a, b, whole = shards
    both = DrivingDataset([b, a])  # any order: the ids are sorted over all shards
    one = DrivingDataset(whole)
    assert both.sample_ids == one.sample_ids == [f"s{i:04d}" for i in range(5)]
    assert both.folder_of("s0001") == a and both.folder_of("s0004") == b
    assert both.stats == NormalizationStats.load(whole / NORMALIZATION_FILE)  # over all 5
    assert both.stats != DrivingDataset(a).stats
    for i in range(5):
        assert both[i].features.equal(one[i].features)


def test_one_folder_given_as_a_list_of_one_is_that_folder(
    shards: tuple[Path, Path, Path],
) -> None:
    a, _, _ = shards
    assert DrivingDataset([a]).sample_ids == DrivingDataset(a).sample_ids


def test_shards_with_other_settings_are_refused_naming_the_field(tmp_path: Path) -> None:
    a = write_shard(tmp_path / "a", range(2))
    other = SETTINGS | {"map": {"resolution": 1.0}}
    b = write_shard(tmp_path / "b", range(2, 4), settings=other)
    with pytest.raises(ValueError, match=r"settings\.map\.resolution: 0\.5 vs 1\.0") as error:
        DrivingDataset([a, b])
    assert str(a) in str(error.value) and str(b) in str(error.value)


def test_shards_with_another_horizon_or_split_are_refused(tmp_path: Path) -> None:
    a = write_shard(tmp_path / "a", range(2))
    short = write_shard(tmp_path / "short", range(0), horizon_steps=50)
    test = write_shard(tmp_path / "test", range(2, 3), split="test")
    with pytest.raises(ValueError, match="horizon_steps: 75 vs 50"):
        DrivingDataset([a, short], normalize=False)
    with pytest.raises(ValueError, match="split: 'train' vs 'test'"):
        DrivingDataset([a, test], normalize=False)


def test_a_sample_in_two_shards_or_a_folder_named_twice_is_refused(tmp_path: Path) -> None:
    a = write_shard(tmp_path / "a", range(2))
    b = write_shard(tmp_path / "b", range(1, 3))
    with pytest.raises(ValueError, match="sample 's0001' is in both --data shards"):
        DrivingDataset([a, b])
    with pytest.raises(ValueError, match="names a folder twice"):
        DrivingDataset([a, tmp_path / "b" / ".." / "a"])


def test_train_and_evaluate_take_several_data_folders(shards: tuple[Path, Path, Path]) -> None:
    from riskmap.cli.evaluate import parse_evaluate
    from riskmap.cli.train import parse_train
    from riskmap.costmaps.run_folder import RunFolder
    from riskmap.irl.run import TrainRunConfig, write_run_config

    a, b, _ = shards
    config, out, _ = parse_train(["--data", str(a), str(b), "--out", str(a.parent / "run")])
    assert config.data == (a, b)
    assert TrainRunConfig(a).to_yaml_dict()["data"] == str(a)  # one folder: as before
    assert config.to_yaml_dict()["data"] == [str(a), str(b)]
    out.mkdir()
    write_run_config(RunFolder(out), config)
    assert RunFolder(out).training_split() == a  # the occupancy fit reads the first shard
    request = parse_evaluate(["--method", "zero", "--data", str(a), str(b), "--out", str(out)])
    assert request.data == (a, b)
    assert parse_evaluate(["--method", "zero", "--data", str(a), "--out", str(out)]).data == a


def test_evaluate_on_shards_equals_evaluate_on_the_whole_folder(tmp_path: Path) -> None:
    from riskmap.experiments.evaluation import EvaluateRequest, evaluate_method
    from riskmap.mppi.config import MPPIConfig

    a = write_shard(tmp_path / "a", range(3), split="test")
    b = write_shard(tmp_path / "b", range(3, 5), split="test", settings=SETTINGS | {"seed": 3})
    whole = write_shard(tmp_path / "whole", range(5), split="test")
    mppi = MPPIConfig.irl().with_(num_samples=32, iterations=1)
    rows = []
    for data, out in (((a, b), "on_shards"), (whole, "on_whole")):
        request = EvaluateRequest(data=data, method="zero", out=tmp_path / out, mppi=mppi)
        written = json.loads(evaluate_method(request).path.read_text())
        rows.append(written["per_sample"])
        if out == "on_shards":
            assert written["settings"]["data"] == [str(a), str(b)]
    assert rows[0] == rows[1] and len(rows[0]) == 5


def test_training_on_shards_gives_the_weights_of_training_on_the_whole_folder(
    shards: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    import torch

    from riskmap.costmaps.checkpoint import load_checkpoint
    from riskmap.costmaps.networks import CostmapNetConfig
    from riskmap.irl.run import train_run
    from riskmap.irl.trainer import TrainConfig
    from riskmap.mppi.config import MPPIConfig

    a, b, whole = shards
    config = TrainConfig(
        model=CostmapNetConfig(kind="linear", members=1),
        mppi=MPPIConfig.irl().with_(num_samples=32, iterations=1),
        epochs=1,
        batch_size=2,
    )
    train_run(config, [a, b], tmp_path / "on_shards")
    train_run(config, whole, tmp_path / "on_whole")
    nets = [
        load_checkpoint(tmp_path / r / "checkpoint.pt")["net"] for r in ("on_shards", "on_whole")
    ]
    for key in nets[1]:
        torch.testing.assert_close(nets[0][key], nets[1][key], rtol=0, atol=0, msg=key)

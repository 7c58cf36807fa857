"""The pipeline commands end to end on the tiny preset: simulate (and resume), stats, train."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from riskmap.cli import main
from riskmap.costmaps.checkpoint import load_checkpoint
from riskmap.data.dataset import DrivingDataset
from riskmap.data.format import list_sample_ids, load_sample, sample_path
from riskmap.experiments.generate import world_seed


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data")
    assert main(["simulate", "--out", str(root / "train"), "--preset", "tiny"]) == 0
    assert (
        main(["simulate", "--out", str(root / "test"), "--preset", "tiny", "--split", "test"]) == 0
    )
    return root


def test_simulate_writes_samples_with_truth_and_disjoint_worlds(dataset: Path) -> None:
    train = DrivingDataset(dataset / "train", with_truth=True)
    assert len(train) > 10
    item = train[0]
    assert item["features"].shape == (12, 80, 80)
    assert item["expert"].shape == (40, 5)
    assert item["truth_cost"].shape == (80, 80)
    report = json.loads((dataset / "train" / "simulate_report.json").read_text())
    test_report = json.loads((dataset / "test" / "simulate_report.json").read_text())
    assert not set(report["worlds"]) & set(test_report["worlds"])
    assert world_seed(0, "train", 0) % 2 == 0 and world_seed(0, "test", 0) % 2 == 1


def test_an_interrupted_simulate_resumes_to_the_same_dataset(dataset: Path, tmp_path: Path) -> None:
    partial = tmp_path / "train"
    assert main(["simulate", "--out", str(partial), "--preset", "tiny"]) == 0
    ids = list_sample_ids(partial)
    for sample_id in ids[len(ids) // 2 :]:  # as if killed halfway
        sample_path(partial, sample_id).unlink()
    (partial / "samples" / ".tmp-leftover").write_bytes(b"half a sample")
    assert main(["simulate", "--out", str(partial), "--preset", "tiny"]) == 0
    assert list_sample_ids(partial) == list_sample_ids(dataset / "train")
    for sample_id in ids:
        a = load_sample(sample_path(partial, sample_id))
        b = load_sample(sample_path(dataset / "train", sample_id))
        np.testing.assert_array_equal(a.features, b.features)
        np.testing.assert_array_equal(a.expert, b.expert)


def test_a_folder_with_other_settings_is_refused(dataset: Path, capsys) -> None:
    assert (
        main(["simulate", "--out", str(dataset / "train"), "--preset", "tiny", "--seed", "3"]) == 2
    )
    assert "seed" in capsys.readouterr().err
    assert main(["simulate", "--out", str(dataset / "x"), "--preset", "huge"]) == 2
    assert "valid: tiny, demo, paper" in capsys.readouterr().err


def test_dataset_stats_writes_the_difficulty_figure(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "difficulty.png"
    assert main(["dataset", "stats", str(dataset / "train"), "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    from riskmap.eval.artifacts import Site

    site = Site.load(dataset / "train" / "expert_site")  # the expert's world, for the report
    assert site.classes.shape == site.hazards.shape and site.class_names[1] == "trail"


def test_train_resumes_to_the_same_result(dataset: Path, tmp_path: Path) -> None:
    common = [
        "train",
        "--data",
        str(dataset / "train"),
        "--model",
        "linear",
        "--ensemble",
        "2",
        "--lr",
        "0.05",
    ]
    assert main([*common, "--epochs", "2", "--out", str(tmp_path / "straight")]) == 0
    assert main([*common, "--epochs", "1", "--out", str(tmp_path / "split")]) == 0
    resumed = [*common, "--epochs", "2", "--out", str(tmp_path / "split"), "--resume"]
    assert main(resumed) == 0
    a = load_checkpoint(tmp_path / "straight" / "checkpoint.pt")
    b = load_checkpoint(tmp_path / "split" / "checkpoint.pt")
    for key in a["net"]:
        torch.testing.assert_close(a["net"][key], b["net"][key], rtol=0, atol=0)
    log = (tmp_path / "split" / "log.jsonl").read_text().splitlines()
    assert [json.loads(line)["epoch"] for line in log] == [1, 2]
    assert (tmp_path / "split" / "config.yaml").exists()
    assert any((tmp_path / "split" / "tensorboard").iterdir()), "TensorBoard events expected"
    assert a["feature_names"][0] == "height_low" and a["normalization"] is not None


def test_train_resume_refuses_other_data_and_fewer_epochs_and_repairs_its_log(
    dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    run = tmp_path / "run"
    common = ["train", "--model", "linear", "--ensemble", "2", "--out", str(run)]
    train = ["--data", str(dataset / "train")]
    assert main([*common, *train, "--epochs", "1"]) == 0
    files = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    first_entry = json.loads((run / "log.jsonl").read_text().splitlines()[0])
    capsys.readouterr()
    # other data (same statistics, other manifest): refused with the difference named
    other = tmp_path / "other"
    shutil.copytree(dataset / "train", other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["settings"]["note"] = "another dataset"
    (other / "manifest.json").write_text(json.dumps(manifest))
    assert main([*common, "--data", str(other), "--epochs", "2", "--resume"]) == 2
    message = capsys.readouterr().err
    assert "trained on other data than --data" in message and "fingerprint" in message
    assert str(dataset / "train") in message  # the data config.yaml names
    # as many epochs as done: a no-op that rewrites nothing
    assert main([*common, *train, "--epochs", "1", "--resume"]) == 0
    assert "already trained 1 of 1 epochs; nothing to do" in capsys.readouterr().out
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == files
    # the log lost its last entry and gained a partial line: both reported, the entry restored
    (run / "log.jsonl").write_text('{"epoch": 2, "mismatch": 0.')
    assert main([*common, *train, "--epochs", "2", "--resume"]) == 0
    warnings = capsys.readouterr().err
    assert f"{run / 'log.jsonl'} line 1 is a partial entry" in warnings
    assert "lacked epoch 1's entry: restored from the checkpoint" in warnings
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [e["epoch"] for e in log] == [1, 2] and log[0] == first_entry
    # fewer epochs than trained: refused
    assert main([*common, *train, "--epochs", "1", "--resume"]) == 2
    assert "--epochs 1 is fewer than the 2 epochs" in capsys.readouterr().err
    # a damaged line inside the log is named, not a bare JSON error
    lines = (run / "log.jsonl").read_text().splitlines()
    (run / "log.jsonl").write_text("garbage\n" + lines[1] + "\n")
    assert main([*common, *train, "--epochs", "2", "--resume"]) == 2
    assert f"{run / 'log.jsonl'} line 1 is not a log entry" in capsys.readouterr().err

"""`riskmap train`'s config system: every field a flag with its default in --help, dotted
overrides and the old flags, and a run's config.yaml that reruns the run exactly; and
``riskmap.irl.train_run`` as a library call."""

from __future__ import annotations

import json
import re
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

import pytest
import torch

from riskmap.cli import main
from riskmap.cli.train import parse_train
from riskmap.costmaps.checkpoint import load_checkpoint
from riskmap.costmaps.networks import CostmapNetConfig
from riskmap.irl import RunFolder, TrainConfig, train_run
from riskmap.mppi import MPPIConfig
from tests.data._synthetic import write_split

FAST = [
    *("--model", "linear", "--ensemble", "2", "--epochs", "1", "--batch-size", "2"),
    *("--mppi.num_samples", "32", "--mppi.iterations", "1", "--validation_samples", "2"),
]
"""A run of seconds on four synthetic samples."""


def _leaves(instance: Any, prefix: str = "") -> dict[str, Any]:
    leaves: dict[str, Any] = {}
    for f in fields(instance):
        value = getattr(instance, f.name)
        if is_dataclass(value):
            leaves |= _leaves(value, f"{prefix}{f.name}.")
        else:
            leaves[f"{prefix}{f.name}"] = value
    return leaves


def _help_blocks(text: str) -> dict[str, str]:
    """Option -> its help text (whitespace collapsed), from an argparse help page."""
    blocks: dict[str, str] = {}
    current = None
    for line in text.splitlines():
        match = re.match(r"^  (--[\w.]+)", line)
        if match:
            current = match.group(1)
            blocks[current] = line
        elif current is not None and line.startswith("   "):
            blocks[current] += " " + line.strip()
        else:
            current = None
    return {k: " ".join(v.split()) for k, v in blocks.items()}


def test_train_help_lists_every_model_trainer_and_mppi_field_with_its_default(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["train", "--help"])
    assert info.value.code == 0
    blocks = _help_blocks(capsys.readouterr().out)
    leaves = _leaves(TrainConfig())
    assert {k for k in leaves if k.startswith("model.")} == {
        f"model.{f.name}" for f in fields(CostmapNetConfig)
    }
    assert {"mppi.num_samples", "mppi.model.v_max", "mppi.noise.alpha"} <= set(leaves)
    for name, default in leaves.items():
        block = blocks.get(f"--{name}")
        assert block is not None, f"--{name} missing from train --help"
        shown = "null" if default is None else str(default)
        assert f"default: {shown})" in block, (name, block)
    # the field's docstring is its help line
    assert "K, sampled control sequences per problem." in blocks["--mppi.num_samples"]
    assert "H, channels per member of the resnet." in blocks["--model.hidden"]


def test_dotted_overrides_and_the_old_flags_set_the_config_fields(tmp_path: Path) -> None:
    argv = ["--data", "d", "--out", str(tmp_path / "o"), "--mppi.num_samples", "4096"]
    config, out, resume = parse_train([*argv, "--model.hidden", "64", "--mppi.noise.alpha", "0.5"])
    assert config.train.mppi.num_samples == 4096 and config.train.model.hidden == 64
    assert config.train.mppi.noise.alpha == 0.5
    assert config.train.mppi.iterations == MPPIConfig.irl().iterations  # the rest: defaults
    assert (out, resume, config.data) == (tmp_path / "o", False, Path("d"))
    old = ["--model", "resnet_sigmoid", "--ensemble", "3", "--lr", "0.05", "--batch-size", "4"]
    old += ["--optimizer", "shared", "--prior-scale", "0", "--val-data", "v", "--resume"]
    config, _, resume = parse_train([*argv, *old])
    model = config.train.model
    assert (model.kind, model.members, model.per_member_optimizer, model.prior_scale) == (
        "resnet_sigmoid",
        3,
        False,
        0.0,
    )
    assert (config.train.learning_rate, config.train.batch_size) == (0.05, 4)
    assert config.val_data == Path("v") and resume


def test_a_bad_field_value_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["train", "--data", "d", "--out", "o", "--mppi.num_samples", "many"])
    assert info.value.code == 2
    assert "mppi.num_samples" in capsys.readouterr().err
    assert main(["train", "--data", "d", "--out", "o", "--model.dropout", "1.5"]) == 2
    assert "dropout must be in [0, 1), got 1.5" in capsys.readouterr().err


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("synthetic") / "train"
    write_split(root, 4)
    return root


def test_a_runs_config_yaml_reproduces_its_first_epoch(data: Path, tmp_path: Path) -> None:
    x, y = tmp_path / "x", tmp_path / "y"
    argv = ["train", "--data", str(data), *FAST, "--model.hidden", "3", "--seed", "4"]
    assert main([*argv, "--mppi.noise.alpha", "0.8", "--out", str(x)]) == 0
    assert main(["train", "--config", str(RunFolder(x).config), "--out", str(y)]) == 0
    (a,), (b,) = RunFolder(x).read_log(), RunFolder(y).read_log()
    del a["ms_per_sample"], b["ms_per_sample"]  # wall time
    assert a == b and a["epoch"] == 1
    first = load_checkpoint(RunFolder(x).checkpoint)
    second = load_checkpoint(RunFolder(y).checkpoint)
    assert first["config"] == second["config"]
    assert first["config"]["mppi"]["noise"]["alpha"] == 0.8 and first["config"]["seed"] == 4
    for key in first["net"]:
        torch.testing.assert_close(first["net"][key], second["net"][key], rtol=0, atol=0)
    assert RunFolder(x).config.read_text() == RunFolder(y).config.read_text()
    # a flag after --config overrides the file
    saved = str(RunFolder(x).config)
    config, _, _ = parse_train(["--config", saved, "--out", "z", "--epochs", "3"])
    assert config.train.epochs == 3 and config.train.mppi.noise.alpha == 0.8


def test_train_run_is_a_library_call(data: Path, tmp_path: Path) -> None:
    config = TrainConfig(
        model=CostmapNetConfig(kind="linear", members=2),
        mppi=MPPIConfig.irl().with_(num_samples=32, iterations=1),
        epochs=1,
        batch_size=2,
        validation_samples=2,
    )
    seen: list[str] = []

    class Events:
        def note(self, text: str) -> None:
            seen.append(f"note {text}")

        def epoch_started(self, epoch: int, samples: int) -> None:
            seen.append(f"start {epoch} {samples}")

        def step_done(self, step: Any) -> None:
            seen.append(f"step {step.samples}")

        def epoch_done(self, entry: dict[str, Any]) -> None:
            seen.append(f"done {entry['epoch']}")

    result = train_run(config, data, tmp_path / "run", progress=Events())
    assert seen == ["start 1 4", "step 2", "step 2", "done 1"]
    assert result.epochs_done == 1 and [e["epoch"] for e in result.entries] == [1]
    assert result.config.mppi.horizon == 75  # the data's horizon_steps
    run = result.run
    assert run.checkpoint.is_file() and run.read_log() == list(result.entries)
    assert json.loads(run.provenance.read_text())["epoch"] == 1
    with pytest.raises(ValueError, match="already holds a run; pass --resume"):
        train_run(config, data, run.root)
    again = train_run(config, data, run.root, resume=True)  # nothing to do: a no-op
    assert again.entries == () and again.epochs_done == 1


def test_an_earlier_versions_config_yaml_is_read_too(tmp_path: Path) -> None:
    """Runs before the config system saved the TrainConfig under ``train`` with provenance."""
    from dataclasses import asdict

    import yaml

    run = tmp_path / "old"
    run.mkdir()
    train = json.loads(json.dumps(asdict(TrainConfig(epochs=7, learning_rate=0.05))))
    saved = {"train": train, "data": "data/train", "seed": 0, "git_revision": "abc"}
    (run / "config.yaml").write_text(yaml.safe_dump(saved))
    config, _, _ = parse_train(["--config", str(run / "config.yaml"), "--out", "new"])
    assert config.train == TrainConfig(epochs=7, learning_rate=0.05)
    assert config.data == Path("data/train")

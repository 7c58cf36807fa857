"""A tiny train/test dataset and a one-epoch linear run, shared by the evaluation tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from riskmap.cli import main


@dataclass(frozen=True)
class TinyWorld:
    """Folders of the shared tiny data."""

    train: Path
    """Training split (tiny preset, seed 0)."""
    test: Path
    """Test split beside it."""
    run: Path
    """A linear ensemble (E = 2) trained one epoch on ``train`` (MPPI K 256, 3 iterations)."""


@pytest.fixture(scope="session")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> TinyWorld:
    root = tmp_path_factory.mktemp("eval_tiny")
    train, test, run = root / "train", root / "test", root / "run_linear"
    assert main(["simulate", "--preset", "tiny", "--out", str(train)]) == 0
    assert main(["simulate", "--preset", "tiny", "--split", "test", "--out", str(test)]) == 0
    train_args = ["--model", "linear", "--ensemble", "2", "--epochs", "1", "--batch-size", "12"]
    train_args += ["--mppi.num_samples", "256", "--mppi.iterations", "3"]  # a cheap inner solve
    assert main(["train", "--data", str(train), *train_args, "--out", str(run)]) == 0
    return TinyWorld(train=train, test=test, run=run)

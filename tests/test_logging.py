"""Logging and TensorBoard (issue 17 items 3-4): -v/-q, plain progress off a terminal, events."""

import json
import logging
from pathlib import Path

import pytest

from riskmap.cli import main
from riskmap.cli.progress import PlainProgress, configure_logging

FAST_TRAIN = [
    "--model", "linear", "--ensemble", "2", "--batch_size", "29",
    "--mppi.num_samples", "64", "--validation_samples", "2",
]  # fmt: skip


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data")
    assert main(["simulate", "-q", "--out", str(root / "train"), "--preset", "tiny"]) == 0
    return root / "train"


def test_verbose_and_quiet_together_are_refused(capsys) -> None:
    for argv in (["nav-table", "-v", "-q", "x"], ["-v", "train", "-q"], ["train", "-q", "-v"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "-v/--verbose and -q/--quiet" in err, argv


def test_plain_progress_writes_a_line_every_ten_percent(caplog) -> None:
    configure_logging(0)
    logging.getLogger("riskmap").propagate = True  # let caplog see the records
    with caplog.at_level(logging.INFO, logger="riskmap"):
        bar = PlainProgress(20, "sample", "epoch 1")
        for _ in range(20):
            bar.update(1)
        bar.close()
    lines = [r.getMessage() for r in caplog.records]
    # n = 1..20 is 5n %, shown when 5n // 10 grows: 5%, 10%, 20%, ..., 100%: 11 lines
    assert len(lines) == 11
    assert lines[0] == "epoch 1: 5% (1/20 sample)" and lines[-1] == "epoch 1: 100% (20/20 sample)"
    logging.getLogger("riskmap").propagate = False


@pytest.mark.slow
def test_quiet_train_prints_only_results(tiny: Path, tmp_path: Path, capsys) -> None:
    argv = ["train", "-q", "--data", str(tiny), *FAST_TRAIN, "--epochs", "1"]
    assert main([*argv, "--out", str(tmp_path / "run")]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert [json.loads(line)["epoch"] for line in out.splitlines()] == [1]


@pytest.mark.slow
def test_a_non_terminal_train_logs_plain_lines_without_carriage_returns(
    tiny: Path, tmp_path: Path, capsys
) -> None:
    argv = ["train", "--data", str(tiny), *FAST_TRAIN, "--epochs", "1"]
    assert main([*argv, "--out", str(tmp_path / "run")]) == 0
    out, err = capsys.readouterr()  # stderr is not a terminal here
    assert "\r" not in err and "\r" not in out
    assert "riskmap: epoch 1: 100% (29/29 sample)" in err.splitlines()
    assert json.loads(out.splitlines()[-1])["epoch"] == 1

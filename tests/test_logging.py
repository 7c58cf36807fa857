"""Logging and TensorBoard (issue 17 items 3-4): -v/-q, plain progress off a terminal, events."""

import json
import logging
from pathlib import Path

import numpy as np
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


def test_plain_progress_writes_a_line_every_ten_percent() -> None:
    configure_logging(0)
    records: list[logging.LogRecord] = []
    catcher = logging.Handler()
    catcher.emit = records.append  # type: ignore[method-assign]
    source = logging.getLogger("riskmap.cli.progress")
    source.addHandler(catcher)  # this logger's own records, whatever other handlers exist
    try:
        bar = PlainProgress(20, "sample", "epoch 1")
        for _ in range(20):
            bar.update(1)
        bar.close()
    finally:
        source.removeHandler(catcher)
    lines = [r.getMessage() for r in records]
    # n = 1..20 is 5n %, shown when 5n // 10 grows: 5%, 10%, 20%, ..., 100%: 11 lines
    assert len(lines) == 11
    assert lines[0] == "epoch 1: 5% (1/20 sample)" and lines[-1] == "epoch 1: 100% (20/20 sample)"


def test_quiet_train_prints_only_results(tiny: Path, tmp_path: Path, capsys) -> None:
    argv = ["train", "-q", "--data", str(tiny), *FAST_TRAIN, "--epochs", "1"]
    assert main([*argv, "--out", str(tmp_path / "run")]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert [json.loads(line)["epoch"] for line in out.splitlines()] == [1]


def test_a_non_terminal_train_logs_plain_lines_without_carriage_returns(
    tiny: Path, tmp_path: Path, capsys
) -> None:
    argv = ["train", "--data", str(tiny), *FAST_TRAIN, "--epochs", "1"]
    assert main([*argv, "--out", str(tmp_path / "run")]) == 0
    out, err = capsys.readouterr()  # stderr is not a terminal here
    assert "\r" not in err and "\r" not in out
    assert "riskmap: epoch 1: 100% (29/29 sample)" in err.splitlines()
    assert json.loads(out.splitlines()[-1])["epoch"] == 1


def test_costmap_image_scales_risk_levels_together_with_y_up() -> None:
    from riskmap.irl.tensorboard_log import costmap_image

    maps = np.zeros((2, 3, 2))  # [R, nx, ny]
    maps[0, 2, 1] = 4.0  # x = 2, y = 1: the top right pixel
    maps[1, 0, 0] = 2.0  # x = 0, y = 0: the bottom left pixel
    images = costmap_image(maps)
    assert images.shape == (2, 1, 2, 3)  # [R, 1, ny, nx]
    assert images[0, 0, 0, 2] == 1.0 and images[0].sum() == 1.0
    assert images[1, 0, 1, 0] == 0.5 and images[1].sum() == 0.5  # one scale: 2 / 4


def test_mean_ci_is_the_student_t_interval() -> None:
    from riskmap.irl.tensorboard_log import mean_ci

    low, high = mean_ci([1.0, 2.0, 3.0])  # mean 2, s = 1, t_0.975(2) = 4.302653
    assert low == pytest.approx(2 - 4.302653 / np.sqrt(3), abs=1e-5)
    assert high == pytest.approx(2 + 4.302653 / np.sqrt(3), abs=1e-5)
    assert mean_ci([1.0]) == (None, None)


def test_hparams_flatten_nested_fields() -> None:
    from riskmap.irl.tensorboard_log import hparams_of
    from riskmap.irl.trainer import TrainConfig

    flat = hparams_of(TrainConfig())
    assert flat["model.kind"] == TrainConfig().model.kind
    assert flat["mppi.noise.alpha"] == TrainConfig().mppi.noise.alpha
    assert flat["grad_clip"] == "None"
    assert all(isinstance(v, bool | int | float | str) for v in flat.values())


def test_log_summary_writes_numbers_and_text(tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from riskmap.irl.tensorboard_log import log_summary

    summary = {"mhd_m": {"mean": 1.5}, "method": "zero", "completed": True, "n": 3}
    folder = log_summary(tmp_path, "navigate", summary)
    assert folder == tmp_path / "tensorboard" / "navigate"
    events = EventAccumulator(str(folder))
    events.Reload()
    assert sorted(events.Tags()["scalars"]) == ["navigate/mhd_m/mean", "navigate/n"]
    assert events.Scalars("navigate/mhd_m/mean")[0].value == 1.5


def test_tensorboard_holds_steps_validation_images_and_hparams_after_a_tiny_train(
    tiny: Path, tmp_path: Path
) -> None:
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    fast = [a if a != "29" else "10" for a in FAST_TRAIN]  # 3 batches per epoch
    argv = ["train", "-q", "--data", str(tiny), *fast, "--validation_samples", "3"]
    assert main([*argv, "--epochs", "2", "--out", str(tmp_path / "run")]) == 0
    board = tmp_path / "run" / "tensorboard"

    def read(folder: Path) -> EventAccumulator:
        events = EventAccumulator(str(folder), size_guidance={"images": 0, "scalars": 0})
        events.Reload()
        return events

    epochs = read(board)
    assert sorted(epochs.Tags()["images"]) == sorted(
        f"costmap/scene{b}/nu{nu}" for b in (0, 1) for nu in ("-0.9", "+0.0", "+0.9")
    )
    image = epochs.Images("costmap/scene0/nu+0.9")
    assert [i.step for i in image] == [1, 2]  # the first and the last epoch
    assert (image[0].width, image[0].height) == (80, 80)
    low = [e.value for e in epochs.Scalars("validation/mhd_ci95_low_m")]
    mhd = [e.value for e in epochs.Scalars("validation/mhd_m")]
    log = [json.loads(x) for x in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert mhd == pytest.approx([e["validation_mhd_m"] for e in log])
    assert all(lo <= m for lo, m in zip(low, mhd, strict=True))
    steps = read(board / "steps")
    assert [e.step for e in steps.Scalars("step/grad_norm")] == [1, 2, 3, 4, 5, 6]
    assert all(e.value > 0 for e in steps.Scalars("step/grad_norm"))
    hparams = read(board / "hparams")
    assert "_hparams_/experiment" in hparams.summary_metadata  # the hparams plugin's table
    assert hparams.Scalars("hparam/validation_mhd_m")[0].value == pytest.approx(mhd[-1])


def test_navigate_tensorboard_needs_a_run(tmp_path: Path, capsys) -> None:
    argv = ["navigate", "--method", "zero", "--preset", "tiny", "--out", str(tmp_path)]
    assert main([*argv, "--tensorboard"]) == 2
    assert "--tensorboard logs into a run's folder: give --run RUN" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # refused before driving


def test_evaluate_tensorboard_needs_a_run(tmp_path: Path, capsys) -> None:
    argv = [
        "evaluate",
        "--method",
        "zero",
        "--data",
        str(tmp_path / "test"),
        "--out",
        str(tmp_path),
    ]
    assert main([*argv, "--tensorboard"]) == 2
    assert "--tensorboard logs into a run's folder: give --run RUN" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # refused before reading or writing anything


def test_evaluate_tensorboard_logs_the_summary_into_the_run(tiny: Path, tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    test = tmp_path / "test"
    simulate = ["simulate", "-q", "--out", str(test), "--preset", "tiny", "--split", "test"]
    assert main([*simulate, "--seed", "1"]) == 0
    run = tmp_path / "run"
    assert (
        main(["train", "-q", "--data", str(tiny), *FAST_TRAIN, "--epochs", "1", "--out", str(run)])
        == 0
    )
    fast = ["--samples", "64", "--iterations", "2"]
    assert (
        main(["evaluate", "-q", "--run", str(run), "--data", str(test), *fast, "--tensorboard"])
        == 0
    )
    events = EventAccumulator(str(run / "tensorboard" / "evaluate"))
    events.Reload()
    evaluation = json.loads((run / "eval_learned_nu0.json").read_text())
    assert events.Scalars("evaluate/mean_mhd_m")[0].value == pytest.approx(evaluation["mean"])

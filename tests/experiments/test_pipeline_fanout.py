"""The pipeline with workers: simulate steps carry ``--workers``; trainings (at a fixed thread
count), evaluations and drives form one stretch of independent steps, submitted together and
announced and finished in order, a kept one skipped, a learned one waiting for its run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import riskmap.experiments.pipeline as pipeline
from riskmap.cli.evaluate import parse_evaluate
from riskmap.cli.simulate import parse_simulate
from riskmap.cli.train import parse_train
from riskmap.experiments.pipeline import (
    NAV_NUS,
    PLANS,
    TRAIN_THREADS,
    VI_SAMPLES,
    Step,
    pipeline_steps,
    plan_steps,
    run_pipeline,
)
from riskmap.experiments.steps import printed, stretches
from riskmap.parallel import FanoutConfig


def test_simulate_carries_the_workers_and_the_rest_goes_to_them_as_one_stretch(
    tmp_path: Path,
) -> None:
    steps = plan_steps(PLANS["tiny"], tmp_path, RecordingEdge(), FanoutConfig(workers=2))
    simulate = [s for s in steps if s.argv[0] == "simulate"]
    assert len(simulate) == 3
    for step in simulate:
        assert parse_simulate(step.argv[1:])[1].fanout == FanoutConfig(workers=2)
        assert not step.independent
    (stretch,) = [s for s in stretches(steps) if len(s) > 1]
    kinds = [s.argv[0] for s in stretch]
    assert set(kinds) == {"train", "dataset", "evaluate", "navigate"}
    assert {s.argv[0] for s in steps if s not in stretch} == {
        "simulate", "table", "nav-table", "report",
    }  # fmt: skip
    (stats,) = [s for s in stretch if s.argv[0] == "dataset"]
    assert stats.shows and not stats.needs  # its summary comes back as text
    made: set[Path] = set()
    for step in stretch:
        assert set(step.needs) <= made, step.argv  # what it waits for comes earlier
        if step.argv[0] == "train":
            run, _, _ = parse_train(step.argv[1:])
            assert run.threads == TRAIN_THREADS == 1  # the same weights wherever it runs
            assert step.makes == Path(step.argv[step.argv.index("--out") + 1])
            made.add(step.makes)
        elif step.argv[0] == "evaluate":
            request = parse_evaluate(step.argv[1:])
            assert request.workers == 1  # one worker each, beside the others
            assert step.needs == ((request.run,) if request.run is not None else ())
        else:
            learned = "--run" in step.argv
            run = Path(step.argv[step.argv.index("--run") + 1]) if learned else None
            assert step.needs == ((run,) if learned else ())
    assert sum(1 for s in stretch if s.needs) == 2 + len(NAV_NUS)  # 2 evaluations, the drives
    plain = pipeline_steps(PLANS["tiny"], tmp_path)
    assert not any("--workers" in s for s in plain)


def test_on_a_gpu_training_and_evaluation_stay_in_this_process(tmp_path: Path) -> None:
    steps = plan_steps(PLANS["tiny"], tmp_path, RecordingEdge(), FanoutConfig(workers=2), "cuda")
    for step in steps:
        if step.argv[0] in ("train", "evaluate"):
            assert not step.independent, step.argv
        if step.argv[0] == "evaluate":
            assert parse_evaluate(step.argv[1:]).workers == 2  # its batches spread instead
    assert all(s.independent for s in steps if s.argv[0] == "navigate")


@pytest.mark.parametrize("name", ["demo", "paper"])
def test_value_iteration_is_timed_on_a_few_samples_after_its_compiling_epoch(
    name: str, tmp_path: Path
) -> None:
    (vi,) = [s for s in pipeline_steps(PLANS[name], tmp_path) if "vi" in s]
    run, _, _ = parse_train(vi[1:])
    assert run.train.algo == "vi"
    assert (run.train.samples_per_epoch, run.train.epochs) == (VI_SAMPLES, 2)
    learned = [s for s in pipeline_steps(PLANS[name], tmp_path) if s[0] == "train" and s != vi]
    assert all(parse_train(s[1:])[0].train.samples_per_epoch is None for s in learned)


class RecordingEdge:
    """A pipeline edge that records what it is told (also used by tests/parallel)."""

    train_progress = None

    def __init__(self) -> None:
        self.announced: list[tuple[str, bool]] = []
        self.shown: list[str] = []

    def announce(self, step: Step, kept: bool) -> None:
        self.announced.append((step.argv[0], kept))

    def dataset_stats(self, split: Path, cost_per_metre: bool = False) -> None:
        pass

    def report(self, root: Path) -> Path:
        return root

    def show(self, text: str) -> None:
        self.shown.append(text)


def test_independent_steps_run_as_one_stretch_in_order(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[str] = []
    kept = tmp_path / "kept.json"
    kept.write_text("{}")

    def step(name: str, independent: bool, done: Path | None = None) -> Step:
        return Step((name,), lambda: calls.append(name), done, independent=independent)

    def plan(*_: Any) -> list[Step]:
        return [
            step("simulate", False),
            step("drive1", True, tmp_path / "1.json"),
            step("drive2", True, kept),
            step("drive3", True, tmp_path / "3.json"),
            step("report", False),
        ]

    monkeypatch.setattr(pipeline, "plan_steps", plan)
    edge = RecordingEdge()
    run_pipeline(PLANS["tiny"], tmp_path, edge, FanoutConfig())
    assert calls == ["simulate", "drive1", "drive3", "report"]  # the kept drive is not rerun
    assert edge.announced == [
        ("simulate", False), ("drive1", False), ("drive2", True), ("drive3", False),
        ("report", False),
    ]  # fmt: skip


def test_a_step_that_shows_hands_what_it_printed_to_the_edge(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def plan(*_: Any) -> list[Step]:
        return [
            Step(("train",), lambda: print("not shown"), independent=True),
            Step(("stats",), lambda: printed(print, "summary"), independent=True, shows=True),
            Step(("report",), lambda: None),
        ]

    monkeypatch.setattr(pipeline, "plan_steps", plan)
    edge = RecordingEdge()
    run_pipeline(PLANS["tiny"], tmp_path, edge, FanoutConfig())
    assert edge.shown == ["summary\n"]  # once, in order, from the step's own capture
    assert capsys.readouterr().out == "not shown\n"

"""The pipeline with workers: simulate and evaluate steps carry ``--workers``; a stretch of
independent steps (the drives) is submitted together and announced and finished in order, a
kept one skipped."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import riskmap.experiments.pipeline as pipeline
from riskmap.cli.evaluate import parse_evaluate
from riskmap.cli.simulate import parse_simulate
from riskmap.experiments.pipeline import PLANS, Step, pipeline_steps, run_pipeline
from riskmap.parallel import FanoutConfig


def test_simulate_and_evaluate_steps_carry_the_workers(tmp_path: Path) -> None:
    steps = pipeline_steps(PLANS["tiny"], tmp_path, FanoutConfig(workers=2))
    simulate = [s for s in steps if s[0] == "simulate"]
    evaluate = [s for s in steps if s[0] == "evaluate"]
    assert len(simulate) == 3 and len(evaluate) >= 3
    for step in simulate:
        assert parse_simulate(step[1:])[1].fanout == FanoutConfig(workers=2)
    for step in evaluate:
        assert parse_evaluate(step[1:]).workers == 2
    plain = pipeline_steps(PLANS["tiny"], tmp_path)
    assert not any("--workers" in s for s in plain)


class _Edge:
    train_progress = None

    def __init__(self) -> None:
        self.announced: list[tuple[str, bool]] = []

    def announce(self, step: Step, kept: bool) -> None:
        self.announced.append((step.argv[0], kept))

    def dataset_stats(self, split: Path, cost_per_metre: bool = False) -> None:
        pass

    def report(self, root: Path) -> Path:
        return root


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
    edge = _Edge()
    run_pipeline(PLANS["tiny"], tmp_path, edge, FanoutConfig())
    assert calls == ["simulate", "drive1", "drive3", "report"]  # the kept drive is not rerun
    assert edge.announced == [
        ("simulate", False), ("drive1", False), ("drive2", True), ("drive3", False),
        ("report", False),
    ]  # fmt: skip

"""The plans' data, training and Table I settings: each step's shown `riskmap` command parses to
exactly what its library call runs; the demo and paper plans simulate with the sighted expert,
plan Table I per metre (every row) and train linear like configuration C."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import riskmap.experiments.evaluation as evaluation
import riskmap.experiments.generate as generate
import riskmap.irl.run as irl_run
from riskmap.cli.evaluate import parse_evaluate
from riskmap.cli.simulate import parse_simulate
from riskmap.cli.train import parse_train
from riskmap.experiments.pipeline import (
    BASELINES,
    PLANS,
    ModelTraining,
    PipelinePlan,
    Step,
    plan_steps,
)


class _Quiet:
    train_progress = None

    def announce(self, step: Step, kept: bool) -> None:
        pass

    def __init__(self) -> None:
        self.stats: list[tuple[Path, bool]] = []

    def dataset_stats(self, split: Path, cost_per_metre: bool = False) -> None:
        self.stats.append((split, cost_per_metre))

    def report(self, root: Path) -> Path:
        return root


def _calls(
    plan: PipelinePlan, out: Path, monkeypatch: pytest.MonkeyPatch
) -> list[tuple[tuple[str, ...], tuple[Any, ...], dict[str, Any]]]:
    """(argv, args, kwargs) of every simulate, train and evaluate step's library call."""
    seen: list[tuple[tuple[Any, ...], dict[str, Any]]] = []

    def record(*args: Any, **kwargs: Any) -> None:
        seen.append((args, kwargs))

    monkeypatch.setattr(generate, "simulate_split", record)
    monkeypatch.setattr(irl_run, "train_run", record)
    monkeypatch.setattr(evaluation, "evaluate_method", record)
    calls = []
    for step in plan_steps(plan, out, _Quiet()):
        if step.argv[0] in ("simulate", "train", "evaluate"):
            step.call()
            calls.append((step.argv, *seen.pop()))
    return calls


@pytest.mark.parametrize("name", sorted(PLANS))
def test_each_shown_command_parses_to_what_its_call_runs(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = _calls(PLANS[name], tmp_path, monkeypatch)
    assert {argv[0] for argv, _, _ in calls} == {"simulate", "train", "evaluate"}
    for argv, args, kwargs in calls:
        if argv[0] == "simulate":
            config, settings = parse_simulate(argv[1:])
            out, preset, split, seed, driving_s = args
            called = kwargs.get("config") or generate.SimulationConfig.from_preset(preset)
            assert called == config, argv
            assert (settings.out, settings.preset, settings.split) == (out, preset, split)
            assert (settings.seed, settings.driving_s) == (seed, driving_s), argv
        elif argv[0] == "train":
            run, out, resume = parse_train(argv[1:])
            assert args[0] == run.train, argv  # the whole TrainConfig
            assert (args[1], args[2], kwargs["val_data"]) == (run.data, out, run.val_data)
            assert resume and kwargs["resume"]
            assert kwargs["threads"] == run.threads == 1  # the weights depend on it
        else:
            assert args[0] == parse_evaluate(argv[1:]), argv  # the whole EvaluateRequest


@pytest.mark.parametrize("name", ["demo", "paper"])
def test_the_demo_and_paper_plans_use_the_setting_where_irl_beats_zero(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = _calls(PLANS[name], tmp_path, monkeypatch)
    simulate = [(argv, kw) for argv, _, kw in calls if argv[0] == "simulate"]
    assert len(simulate) == 3  # train, test, validation: all with the sighted expert
    for argv, kwargs in simulate:
        assert kwargs["config"].expert.sighted  # and the shown command's (test above)
        assert argv[argv.index("--expert.sighted") + 1] == "true"
    evaluate = [(argv, args[0]) for argv, args, _ in calls if argv[0] == "evaluate"]
    methods = [request.method for _, request in evaluate]
    assert methods.count("learned") == len(PLANS[name].models) * len(PLANS[name].train_seeds)
    assert set(methods) == {"learned", *BASELINES}  # every Table I row ...
    for argv, request in evaluate:  # ... planned per metre, shown so
        assert request.mppi.cost_per_metre
        assert argv[argv.index("--mppi.cost_per_metre") + 1] == "true"
    trained = {}
    for argv, args, _ in calls:
        if argv[0] == "train" and args[0].algo == "mppi":
            config = args[0]
            trained[config.model.kind] = (config.model.members, config.learning_rate, config.epochs)
    assert trained["linear"] == ((4, 1e-2, 24) if name == "demo" else (4, 1e-2, 10))  # C
    assert trained["resnet_sigmoid"] == ((16, 1e-3, 5) if name == "demo" else (16, 1e-3, 10))


def test_a_plan_without_the_per_metre_planner_shows_no_flag(tmp_path: Path) -> None:
    from dataclasses import replace

    from riskmap.experiments.pipeline import pipeline_steps

    plan = replace(PLANS["demo"], sighted_expert=False, cost_per_metre=False)
    steps = pipeline_steps(plan, tmp_path)
    assert not any("--mppi.cost_per_metre" in s or "--expert.sighted" in s for s in steps)
    train = [s for s in steps if s[0] == "train" and "resnet_sigmoid" in s and "vi" not in s]
    assert "--lr" not in train[0]  # the default step size is not shown


def test_a_plan_must_say_how_every_model_is_trained() -> None:
    with pytest.raises(ValueError, match=r"training must name every model.*'linear'"):
        PipelinePlan(
            data_preset="tiny",
            val_driving_s=8.0,
            models=("resnet_sigmoid", "linear"),
            train_seeds=(0,),
            training={"resnet_sigmoid": ModelTraining(epochs=1, ensemble=2)},
            vi_model="resnet_sigmoid",
            vi_epochs=1,
            nav_preset="tiny",
            nav_model="resnet_sigmoid",
            course_seeds=(1,),
        )


@pytest.mark.parametrize(
    ("epochs", "ensemble", "learning_rate"), [(0, 4, 1e-2), (24, 0, 1e-2), (24, 4, 0.0)]
)
def test_a_model_training_out_of_range_is_refused(
    epochs: int, ensemble: int, learning_rate: float
) -> None:
    with pytest.raises(ValueError, match="epochs >= 1, ensemble >= 1 and learning_rate > 0"):
        ModelTraining(epochs=epochs, ensemble=ensemble, learning_rate=learning_rate)


@pytest.mark.parametrize("name", sorted(PLANS))
def test_the_stats_step_plans_its_headroom_like_table_one(name: str, tmp_path: Path) -> None:
    from riskmap.cli.commands import parse_stats

    edge = _Quiet()
    plan = PLANS[name]
    (step,) = [s for s in plan_steps(plan, tmp_path, edge) if s.argv[:2] == ("dataset", "stats")]
    step.call()
    shown = parse_stats(step.argv[2:])
    assert edge.stats == [(shown.dir, shown.cost_per_metre)]
    assert shown.cost_per_metre == plan.cost_per_metre

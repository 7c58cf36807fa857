"""The experiment plans: each step is a command the CLI accepts; the paper plan is full-size."""

from pathlib import Path

import pytest

from riskmap.cli import build_parser
from riskmap.experiments.pipeline import (
    NAV_CONTROLS,
    PAPER_NAV_NUS,
    PLANS,
    navigation_result_path,
    pipeline_steps,
    run_name,
)


@pytest.mark.parametrize("name", sorted(PLANS))
def test_every_step_parses_as_a_riskmap_command(name: str, tmp_path: Path) -> None:
    parser = build_parser()
    for step in pipeline_steps(PLANS[name], tmp_path):
        args = parser.parse_args(step)
        assert callable(args.handler), step


def test_the_paper_plan_trains_four_approximators_on_three_seeds(tmp_path: Path) -> None:
    steps = pipeline_steps(PLANS["paper"], tmp_path)
    trained = [s for s in steps if s[0] == "train" and "vi" not in s]
    pairs = {(s[s.index("--model") + 1], s[s.index("--seed") + 1]) for s in trained}
    models = ("linear", "linear_sigmoid", "resnet", "resnet_sigmoid")
    assert pairs == {(m, str(seed)) for m in models for seed in (0, 1, 2)}
    assert all(s[s.index("--preset") + 1] == "paper" for s in steps if s[0] == "simulate")
    table = next(s for s in steps if s[0] == "table")
    assert len(table[table.index("--runs") + 1 : table.index("--out")]) == 12 + 1 + 1


@pytest.mark.parametrize(("name", "courses"), [("demo", 4), ("paper", 10)])
def test_each_course_is_driven_by_every_method(name: str, courses: int, tmp_path: Path) -> None:
    plan = PLANS[name]
    steps = pipeline_steps(plan, tmp_path)
    drives = [navigation_result_path(s) for s in steps]
    names = {p.name for p in drives if p is not None}
    expected = set()
    for course in plan.course_seeds:
        expected |= {f"nav_{m}_nu0_course{course}.json" for m in NAV_CONTROLS}
        expected |= {f"nav_learned_nu{nu:g}_course{course}.json" for nu in plan.nav_nus}
    assert names == expected
    assert len(plan.course_seeds) >= courses
    assert all(seed % 2 == 1 for seed in plan.course_seeds)  # held-out worlds
    navigate = [s for s in steps if s[0] == "navigate"]
    assert {s[s.index("--seed") + 1] for s in navigate} == {"0"}  # one MPPI seed for all
    assert {s[s.index("--preset") + 1] for s in navigate} == {plan.nav_preset}
    if name == "paper":
        assert plan.nav_nus == PAPER_NAV_NUS and plan.nav_preset == "default"  # 1.6 km


def test_run_names_keep_seed_zero_plain() -> None:
    assert run_name("resnet", 0) == "resnet"
    assert run_name("resnet", 2) == "resnet-seed2"
